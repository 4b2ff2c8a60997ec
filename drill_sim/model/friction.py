"""Set-valued friction laws of the rig (thesis section 3.2.1, 3.2.3, 4.1), in a registry.

Every law has the form (3.3)/(3.18)::

    T_f(w) = T_c(w) sgn(w)            for w != 0   (slip branch)
    T_f(0) in [lo, hi]                for w == 0   (stick interval)

and is continuous at the edges of the stick interval (T_c(0+) = hi,
-T_c(0-) = lo), as the thesis requires to keep solutions unique (3.2.1).
In stick the torque is not a function of w: it is whatever the rest of the
system needs to keep w = 0 (the holding torque); :meth:`select` gives the
(3.3) selection ``clip(T_ext, lo, hi)``.

**The registry.** A law is one frozen dataclass whose fields are named after the
:class:`~drill_sim.model.parameters.RigParameters` fields it reads (that is how a law
declares its parameters), with a ``name``, the ``disc`` it acts on and a thesis
``reference``; :func:`register_law` makes it selectable by the parameter
``friction_law`` (lower disc) or ``upper_friction_law`` (upper disc). Everything that
needs a law (models, simulator, equilibria, parameter validation, ROS descriptors,
estimator) asks the registry, so adding a law is one class and one registration::

    @register_law
    @dataclass(frozen=True)
    class MyLaw(LowerFriction):
        name = "my_law"
        reference = "(x.y)"
        T_sl: float
        b_l: float
        ...  # T_s, magnitude, magnitude_slope

Lower laws are symmetric and given by their magnitude T_cl(|w|). Upper laws are
affine on each slip branch, T_fu = offset(s) + slope_of(s) w: the closed-form stick
phase (:mod:`drill_sim.simulate.stick_phase`) and the upper stage's exact simulator
(:func:`drill_sim.identification.stages.simulate_upper`) rely on that.

Magnitude functions take ``xp`` (``math`` or ``numpy``) so one formula
serves the simulator's scalar right-hand sides and vectorised post-processing.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from drill_sim.model import equations as eq

if TYPE_CHECKING:  # friction.py is imported by parameters.py, not the other way round
    from drill_sim.model.parameters import RigParameters

#: the RigParameters field that names each disc's law
LAW_PARAMETER = {"lower": "friction_law", "upper": "upper_friction_law"}
_FIELD_NAMES: dict[type, tuple[str, ...]] = {}


class FrictionLaw:
    """What every law offers: the stick interval, the slip torque and its slope.

    ``name``, ``disc`` and ``reference`` identify a registered law; its dataclass fields
    are the RigParameters it reads.
    """

    name: ClassVar[str] = ""
    disc: ClassVar[str] = ""
    reference: ClassVar[str] = ""
    #: id of the law's compiled form in :mod:`drill_sim.model.equations` (lower laws), or
    #: None: a law without one runs on the simulator's Python path
    kernel_id: ClassVar[int | None] = None

    def kernel_parameters(self) -> np.ndarray:
        """The parameter array of the compiled form (see ``kernel_id``)."""
        return np.zeros(0)

    @property
    def lo(self) -> float:  # pragma: no cover - every disc's base overrides it
        raise NotImplementedError

    @property
    def hi(self) -> float:  # pragma: no cover
        raise NotImplementedError

    def slip_torque(self, w, xp=np):  # pragma: no cover
        """T_f(w) for w != 0, N m; w in rad/s (scalar or array)."""
        raise NotImplementedError

    def select(self, w, T_ext):
        """Set-valued law (3.3): slip torque where w != 0, clip(T_ext) where w == 0."""
        w = np.asarray(w, dtype=float)
        stick = np.clip(T_ext, self.lo, self.hi)
        return np.where(w == 0, stick, self.slip_torque(np.where(w == 0, 1.0, w)))

    def problem(self) -> tuple[str, str] | None:
        """(parameter, why) of the first inconsistent value, or None (checked on loading)."""
        return None

    @classmethod
    def parameter_names(cls) -> tuple[str, ...]:
        """The RigParameters fields this law reads, in constructor order."""
        names = _FIELD_NAMES.get(cls)
        if names is None:  # cached: equilibria build laws inside their root searches
            names = _FIELD_NAMES[cls] = tuple(f.name for f in dataclasses.fields(cls))
        return names

    @classmethod
    def from_parameters(cls, p: RigParameters) -> FrictionLaw:
        return cls(*[getattr(p, n) for n in cls.parameter_names()])


class UpperFriction(FrictionLaw):
    """Base of the upper laws: affine on each slip branch, T_fu = offset(s) + slope_of(s) w.

    A law defines :meth:`offset` (the torque at w -> 0 with sign s, an edge of the stick
    interval) and :meth:`slope_of`; the rest follows.
    """

    disc: ClassVar[str] = "upper"

    def offset(self, s: int) -> float:  # pragma: no cover
        """Torque at w -> 0 on the slip branch of sign s (N m)."""
        raise NotImplementedError

    def slope_of(self, s: int) -> float:  # pragma: no cover
        """dT_fu/dw on the slip branch of sign s (N m s/rad)."""
        raise NotImplementedError

    @property
    def lo(self) -> float:
        return self.offset(-1)

    @property
    def hi(self) -> float:
        return self.offset(1)

    def slip_torque(self, w, xp=np):
        if xp is np:
            w = np.asarray(w, dtype=float)
            return np.where(w > 0, self.offset(1) + self.slope_of(1) * w,
                            self.offset(-1) + self.slope_of(-1) * w)
        s = 1 if w > 0 else -1
        return self.offset(s) + self.slope_of(s) * w

    def slope(self, w):
        """dT_fu/dw at w != 0, N m s/rad."""
        return np.where(np.asarray(w, dtype=float) > 0, self.slope_of(1), self.slope_of(-1))


class LowerFriction(FrictionLaw):
    """Base of the symmetric lower laws: T_fl(w) = T_cl(|w|) sgn(w), stick [-T_s, T_s]."""

    disc: ClassVar[str] = "lower"

    @property
    def T_s(self) -> float:  # pragma: no cover - overridden
        raise NotImplementedError

    @property
    def lo(self) -> float:
        return -self.T_s

    @property
    def hi(self) -> float:
        return self.T_s

    def magnitude(self, w_abs, xp=np):
        """T_cl(|w|) >= 0 for |w| > 0, N m.

        For a negative argument the smooth continuation of the slip branch is
        returned (linear terms stay linear): the simulator's Runge-Kutta stages
        may overshoot a stick event slightly and need a smooth field there.
        """
        raise NotImplementedError  # pragma: no cover

    def magnitude_slope(self, w_abs, xp=np):
        """d T_cl / d|w|, N m s/rad."""
        raise NotImplementedError  # pragma: no cover

    def slip_torque(self, w, xp=np):
        """T_fl(w) for w != 0, N m (odd in w)."""
        if xp is np:
            w = np.asarray(w, dtype=float)
            return np.sign(w) * self.magnitude(np.abs(w))
        return math.copysign(self.magnitude(abs(w), math), w)

    def slope(self, w):
        """d T_fl / dw at w != 0 (the friction damping d_l of (4.18)), N m s/rad."""
        return self.magnitude_slope(np.abs(np.asarray(w, dtype=float)))

    def select(self, w, T_ext):
        w = np.asarray(w, dtype=float)
        return np.where(w == 0, np.clip(T_ext, self.lo, self.hi), self.slip_torque(w))


def _equations(xp):
    """The law formulas of :mod:`drill_sim.model.equations` for floats (xp = math) or
    arrays (xp = numpy)."""
    return eq if xp is math else eq.vectorised


# ------------------------------------------------------------------------ registry
_REGISTRY: dict[str, dict[str, type[FrictionLaw]]] = {disc: {} for disc in LAW_PARAMETER}
_BASES = {"lower": LowerFriction, "upper": UpperFriction}


def register_law(cls: type[FrictionLaw]) -> type[FrictionLaw]:
    """Make ``cls`` selectable by its ``name`` for its ``disc`` (usable as a decorator)."""
    if cls.disc not in _REGISTRY:
        raise ValueError(f"friction law {cls.__name__}: disc {cls.disc!r} is not one of "
                         f"{'|'.join(_REGISTRY)}")
    if not (dataclasses.is_dataclass(cls) and issubclass(cls, _BASES[cls.disc])):
        raise TypeError(f"friction law {cls.__name__}: expected a dataclass derived from "
                        f"{_BASES[cls.disc].__name__}")
    table = _REGISTRY[cls.disc]
    if not cls.name or cls.name in table:
        raise ValueError(f"{cls.disc} friction law name {cls.name!r} is empty or already "
                         f"registered")
    table[cls.name] = cls
    return cls


def unregister_law(disc: str, name: str) -> None:
    """Remove a law registered with :func:`register_law` (KeyError if there is none)."""
    del _REGISTRY[disc][name]


def law_names(disc: str) -> tuple[str, ...]:
    """Names of the registered laws of ``disc`` (``lower`` or ``upper``), in order."""
    return tuple(_REGISTRY[disc])


def law_class(disc: str, name: str) -> type[FrictionLaw]:
    """The registered law class of ``disc`` called ``name``."""
    try:
        return _REGISTRY[disc][name]
    except KeyError:
        raise ValueError(f"unknown {disc} friction law {name!r} (known: "
                         f"{', '.join(_REGISTRY.get(disc, ()))})") from None


def friction_law(disc: str, p: RigParameters) -> FrictionLaw:
    """The law of ``disc`` chosen by ``p`` (``p.friction_law`` or ``p.upper_friction_law``)."""
    return law_class(disc, getattr(p, LAW_PARAMETER[disc])).from_parameters(p)


def lower_friction(p: RigParameters) -> LowerFriction:
    """The lower law chosen by ``p.friction_law``."""
    return friction_law("lower", p)


def upper_friction(p: RigParameters) -> UpperFriction:
    """The upper law chosen by ``p.upper_friction_law``."""
    return friction_law("upper", p)


# ------------------------------------------------------------------------ upper laws
@register_law
@dataclass(frozen=True)
class AsymmetricUpperFriction(UpperFriction):
    """Upper friction (3.26): asymmetric Coulomb + viscous, T_su, dT_su, b_u, db_u.

    T_cu(w) = T_su + dT_su sgn(w) + b_u |w| + db_u w, stick interval
    [-T_su + dT_su, T_su + dT_su].
    """

    name: ClassVar[str] = "asymmetric"
    reference: ClassVar[str] = "(3.26)"

    T_su: float
    dT_su: float
    b_u: float
    db_u: float

    def offset(self, s: int) -> float:
        return self.T_su + self.dT_su if s > 0 else -self.T_su + self.dT_su

    def slope_of(self, s: int) -> float:
        return self.b_u + self.db_u if s > 0 else self.b_u - self.db_u

    def problem(self) -> tuple[str, str] | None:
        if abs(self.dT_su) > self.T_su:
            return "dT_su", f"|dT_su| must not exceed T_su = {self.T_su!r} (stick interval (3.26))"
        if abs(self.db_u) > self.b_u:
            return "db_u", f"|db_u| must not exceed b_u = {self.b_u!r} (viscous slopes b_u +- db_u)"
        return None


# ------------------------------------------------------------------------ lower laws
@register_law
@dataclass(frozen=True)
class StribeckFriction(LowerFriction):
    """(4.1): T_cl(w) = T_cl + (T_sl - T_cl) exp(-|w/omega_sl|^delta_sl) + b_l |w|.

    With delta_sl > 1 the slope at 0+ is +b_l: positive damping at very low
    speed, negative in the Stribeck region, positive again at high speed
    (the "humped" law of figure 4.1).
    """

    name: ClassVar[str] = "stribeck"
    reference: ClassVar[str] = "(4.2)"

    T_sl: float
    T_cl: float
    omega_sl: float
    delta_sl: float
    b_l: float

    @property
    def T_s(self) -> float:
        return self.T_sl

    kernel_id: ClassVar[int] = eq.STRIBECK

    def kernel_parameters(self) -> np.ndarray:
        return np.array([self.T_sl, self.T_cl, self.omega_sl, self.delta_sl, self.b_l])

    def magnitude(self, w_abs, xp=np):
        return _equations(xp).stribeck_magnitude(w_abs, self.T_sl, self.T_cl, self.omega_sl,
                                                 self.delta_sl, self.b_l)

    def magnitude_slope(self, w_abs, xp=np):
        a = abs(w_abs) / self.omega_sl
        z = a ** self.delta_sl
        # d/dw exp(-z) = -exp(-z) * delta a^(delta-1) / omega_sl, no division by w at 0
        dz = self.delta_sl / self.omega_sl * a ** (self.delta_sl - 1.0)
        return -(self.T_sl - self.T_cl) * xp.exp(-z) * dz + self.b_l

    def problem(self) -> tuple[str, str] | None:
        if self.T_cl > self.T_sl:
            return "T_cl", f"Coulomb level above the static level T_sl = {self.T_sl!r}"
        return None


@register_law
@dataclass(frozen=True)
class CoulombFriction(LowerFriction):
    """Coulomb law (figure 3.9a): T_cl(w) = T_sl."""

    name: ClassVar[str] = "coulomb"
    reference: ClassVar[str] = "(figure 3.9a)"

    T_sl: float

    @property
    def T_s(self) -> float:
        return self.T_sl

    kernel_id: ClassVar[int] = eq.COULOMB

    def kernel_parameters(self) -> np.ndarray:
        return np.array([self.T_sl])

    def magnitude(self, w_abs, xp=np):
        return _equations(xp).coulomb_magnitude(w_abs, self.T_sl)

    def magnitude_slope(self, w_abs, xp=np):
        return 0.0 * w_abs


@register_law
@dataclass(frozen=True)
class CoulombViscousFriction(LowerFriction):
    """Coulomb + viscous (figure 3.9c): T_cl(w) = T_sl + b_l |w|.

    With T_sl = 0 this is the purely viscous law T_fl = b_l w of section 5.2.4.
    """

    name: ClassVar[str] = "coulomb_viscous"
    reference: ClassVar[str] = "(figure 3.9c)"

    T_sl: float
    b_l: float

    @property
    def T_s(self) -> float:
        return self.T_sl

    kernel_id: ClassVar[int] = eq.COULOMB_VISCOUS

    def kernel_parameters(self) -> np.ndarray:
        return np.array([self.T_sl, self.b_l])

    def magnitude(self, w_abs, xp=np):
        return _equations(xp).coulomb_viscous_magnitude(w_abs, self.T_sl, self.b_l)

    def magnitude_slope(self, w_abs, xp=np):
        return self.b_l + 0.0 * w_abs


@register_law
@dataclass(frozen=True)
class NeuralFriction(LowerFriction):
    """Neural-network law (3.5): T_cl(w) = T_sl + sum_i nn_T_i tanh(nn_w_i |w|) + b_l |w|.

    (3.5) writes 1 - 2/(1 + exp(2 w_i v)) = tanh(w_i v); we apply it to |w| so
    the law is symmetric like the others (as printed, with v instead of |v|,
    the negative branch would mirror the hump into the wrong sign).
    """

    name: ClassVar[str] = "neural"
    reference: ClassVar[str] = "(3.5)"

    T_sl: float
    nn_T: tuple[float, ...]
    nn_w: tuple[float, ...]
    b_l: float

    @property
    def T_s(self) -> float:
        return self.T_sl

    kernel_id: ClassVar[int] = eq.NEURAL

    def kernel_parameters(self) -> np.ndarray:
        return np.array([self.T_sl, self.b_l, len(self.nn_T), *self.nn_T, *self.nn_w], float)

    def magnitude(self, w_abs, xp=np):
        return _equations(xp).neural_magnitude(w_abs, self.T_sl, self.b_l, self.nn_T, self.nn_w)

    def magnitude_slope(self, w_abs, xp=np):
        total = self.b_l + 0.0 * w_abs
        for T, w in zip(self.nn_T, self.nn_w, strict=True):
            total = total + T * w / xp.cosh(w * w_abs) ** 2
        return total

    def problem(self) -> tuple[str, str] | None:
        if len(self.nn_T) != len(self.nn_w):
            return "nn_w", f"needs as many weights as nn_T has entries ({len(self.nn_T)})"
        if not self.nn_T:
            return "nn_T", "the neural law (3.5) needs at least one node"
        return None


# ---------------------------------------------------------------- bearing and brake
@dataclass(frozen=True)
class BearingFriction(CoulombViscousFriction):
    """Bearing part of the lower friction (3.31): T_cla(w) = T_sla + b_la |w|, values (3.34).

    The Coulomb + viscous law on the bearings' own parameters; not a choosable law (the
    bearings are there whatever the brake's law), so not registered.
    """

    @classmethod
    def parameter_names(cls) -> tuple[str, ...]:
        return ("T_sla", "b_la")


def bearing_friction(p: RigParameters) -> BearingFriction:
    return BearingFriction.from_parameters(p)


def brake_torque(T_fl, w, lower: LowerFriction, bearing: BearingFriction):
    """Brake part T_flb = T_fl - T_fla of the lower friction (3.19), N m.

    In slip both parts are functions of w. In stick both are set-valued and
    only their sum (the holding torque) is determined; we split it in
    proportion to the static levels, T_flb = T_fl (T_sl - T_sla) / T_sl, which
    keeps each part inside its own stick interval. Floats in, a float out.
    """
    share = (lower.T_s - bearing.T_s) / lower.T_s if lower.T_s > 0 else 1.0
    if isinstance(T_fl, float) and isinstance(w, float):
        return T_fl - bearing.slip_torque(w, math) if w != 0 else T_fl * share
    T_fl = np.asarray(T_fl, dtype=float)
    w = np.asarray(w, dtype=float)
    slipping = w != 0
    slip_part = T_fl - bearing.slip_torque(np.where(slipping, w, 1.0))
    return np.where(slipping, slip_part, T_fl * share)


__all__ = ["FrictionLaw", "UpperFriction", "LowerFriction", "AsymmetricUpperFriction",
           "StribeckFriction", "CoulombFriction", "CoulombViscousFriction", "NeuralFriction",
           "BearingFriction", "LAW_PARAMETER", "register_law", "unregister_law", "law_names",
           "law_class", "friction_law", "lower_friction", "upper_friction",
           "bearing_friction", "brake_torque"]
