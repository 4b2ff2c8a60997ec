"""Set-valued friction laws of the rig (thesis section 3.2.1, 3.2.3, 4.1).

Every law has the form (3.3)/(3.18)::

    T_f(w) = T_c(w) sgn(w)            for w != 0   (slip branch)
    T_f(0) in [lo, hi]                for w == 0   (stick interval)

and is continuous at the edges of the stick interval (T_c(0+) = hi,
-T_c(0-) = lo), as the thesis requires to keep solutions unique (3.2.1).
In stick the torque is not a function of w: it is whatever the rest of the
system needs to keep w = 0 (the holding torque); :meth:`select` gives the
(3.3) selection ``clip(T_ext, lo, hi)``.

Magnitude functions take ``xp`` (``math`` or ``numpy``) so one formula
serves the simulator's scalar right-hand sides and vectorised post-processing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drill_sim.model.parameters import RigParameters


@dataclass(frozen=True)
class UpperFriction:
    """Upper friction (3.26): asymmetric Coulomb + viscous, T_su, dT_su, b_u, db_u.

    T_cu(w) = T_su + dT_su sgn(w) + b_u |w| + db_u w, stick interval
    [-T_su + dT_su, T_su + dT_su]. For slip with sign ``s`` the torque is
    affine in w: ``offset(s) + slope_of(s) * w``.
    """

    T_su: float
    dT_su: float
    b_u: float
    db_u: float

    @property
    def lo(self) -> float:
        return -self.T_su + self.dT_su

    @property
    def hi(self) -> float:
        return self.T_su + self.dT_su

    def offset(self, s: int) -> float:
        """Torque at w -> 0 on the slip branch of sign s (N m)."""
        return self.hi if s > 0 else self.lo

    def slope_of(self, s: int) -> float:
        """dT_fu/dw on the slip branch of sign s: b_u + db_u or b_u - db_u (N m s/rad)."""
        return self.b_u + self.db_u if s > 0 else self.b_u - self.db_u

    def slip_torque(self, w, xp=np):
        """T_fu(w) for w != 0 (3.26), N m; w in rad/s (scalar or array)."""
        w = np.asarray(w, dtype=float) if xp is np else w
        if xp is np:
            return np.where(w > 0, self.hi + (self.b_u + self.db_u) * w,
                            self.lo + (self.b_u - self.db_u) * w)
        return self.offset(1 if w > 0 else -1) + self.slope_of(1 if w > 0 else -1) * w

    def select(self, w, T_ext):
        """Set-valued law (3.3): slip torque where w != 0, clip(T_ext) where w == 0."""
        w = np.asarray(w, dtype=float)
        stick = np.clip(T_ext, self.lo, self.hi)
        safe = np.where(w == 0, 1.0, w)
        return np.where(w == 0, stick, self.slip_torque(safe))


@dataclass(frozen=True)
class LowerFriction:
    """Base of the symmetric lower laws: T_fl(w) = T_cl(|w|) sgn(w), stick [-T_s, T_s]."""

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
        """Set-valued law (3.3): slip torque where w != 0, clip(T_ext) where w == 0."""
        w = np.asarray(w, dtype=float)
        return np.where(w == 0, np.clip(T_ext, self.lo, self.hi), self.slip_torque(w))


@dataclass(frozen=True)
class StribeckFriction(LowerFriction):
    """(4.1): T_cl(w) = T_cl + (T_sl - T_cl) exp(-|w/omega_sl|^delta_sl) + b_l |w|.

    With delta_sl > 1 the slope at 0+ is +b_l: positive damping at very low
    speed, negative in the Stribeck region, positive again at high speed
    (the "humped" law of figure 4.1).
    """

    T_sl: float
    T_cl: float
    omega_sl: float
    delta_sl: float
    b_l: float

    @property
    def T_s(self) -> float:
        return self.T_sl

    def magnitude(self, w_abs, xp=np):
        return (self.T_cl + (self.T_sl - self.T_cl)
                * xp.exp(-(abs(w_abs) / self.omega_sl) ** self.delta_sl) + self.b_l * w_abs)

    def magnitude_slope(self, w_abs, xp=np):
        a = abs(w_abs) / self.omega_sl
        z = a ** self.delta_sl
        # d/dw exp(-z) = -exp(-z) * delta a^(delta-1) / omega_sl, no division by w at 0
        dz = self.delta_sl / self.omega_sl * a ** (self.delta_sl - 1.0)
        return -(self.T_sl - self.T_cl) * xp.exp(-z) * dz + self.b_l


@dataclass(frozen=True)
class CoulombFriction(LowerFriction):
    """Coulomb law (figure 3.9a): T_cl(w) = T_sl."""

    T_sl: float

    @property
    def T_s(self) -> float:
        return self.T_sl

    def magnitude(self, w_abs, xp=np):
        return self.T_sl + 0.0 * w_abs

    def magnitude_slope(self, w_abs, xp=np):
        return 0.0 * w_abs


@dataclass(frozen=True)
class CoulombViscousFriction(LowerFriction):
    """Coulomb + viscous (figure 3.9c): T_cl(w) = T_sl + b_l |w|.

    With T_sl = 0 this is the purely viscous law T_fl = b_l w of section 5.2.4.
    """

    T_sl: float
    b_l: float

    @property
    def T_s(self) -> float:
        return self.T_sl

    def magnitude(self, w_abs, xp=np):
        return self.T_sl + self.b_l * w_abs

    def magnitude_slope(self, w_abs, xp=np):
        return self.b_l + 0.0 * w_abs


@dataclass(frozen=True)
class NeuralFriction(LowerFriction):
    """Neural-network law (3.5): T_cl(w) = T_s + sum_i T_i tanh(w_i |w|) + b_v |w|.

    (3.5) writes 1 - 2/(1 + exp(2 w_i v)) = tanh(w_i v); we apply it to |w| so
    the law is symmetric like the others (as printed, with v instead of |v|,
    the negative branch would mirror the hump into the wrong sign).
    """

    T_static: float
    T_i: tuple[float, ...]
    w_i: tuple[float, ...]
    b_v: float

    @property
    def T_s(self) -> float:
        return self.T_static

    def magnitude(self, w_abs, xp=np):
        total = self.T_static + self.b_v * w_abs
        for T, w in zip(self.T_i, self.w_i, strict=True):
            total = total + T * xp.tanh(w * w_abs)
        return total

    def magnitude_slope(self, w_abs, xp=np):
        total = self.b_v + 0.0 * w_abs
        for T, w in zip(self.T_i, self.w_i, strict=True):
            total = total + T * w / xp.cosh(w * w_abs) ** 2
        return total


@dataclass(frozen=True)
class BearingFriction(CoulombViscousFriction):
    """Bearing part of the lower friction (3.31): T_cla(w) = T_sla + b_la |w|, values (3.34)."""


def upper_friction(p: RigParameters) -> UpperFriction:
    return UpperFriction(p.T_su, p.dT_su, p.b_u, p.db_u)


def lower_friction(p: RigParameters) -> LowerFriction:
    """The lower law chosen by ``p.friction_law``."""
    if p.friction_law == "stribeck":
        return StribeckFriction(p.T_sl, p.T_cl, p.omega_sl, p.delta_sl, p.b_l)
    if p.friction_law == "coulomb":
        return CoulombFriction(p.T_sl)
    if p.friction_law == "coulomb_viscous":
        return CoulombViscousFriction(p.T_sl, p.b_l)
    if p.friction_law == "neural":
        return NeuralFriction(p.T_sl, tuple(p.nn_T), tuple(p.nn_w), p.b_l)
    raise ValueError(f"unknown friction_law {p.friction_law!r}")


def bearing_friction(p: RigParameters) -> BearingFriction:
    return BearingFriction(p.T_sla, p.b_la)


def brake_torque(T_fl, w, lower: LowerFriction, bearing: BearingFriction):
    """Brake part T_flb = T_fl - T_fla of the lower friction (3.19), N m.

    In slip both parts are functions of w. In stick both are set-valued and
    only their sum (the holding torque) is determined; we split it in
    proportion to the static levels, T_flb = T_fl (T_sl - T_sla) / T_sl, which
    keeps each part inside its own stick interval.
    """
    T_fl = np.asarray(T_fl, dtype=float)
    w = np.asarray(w, dtype=float)
    share = (lower.T_s - bearing.T_s) / lower.T_s if lower.T_s > 0 else 1.0
    slipping = w != 0
    slip_part = T_fl - bearing.slip_torque(np.where(slipping, w, 1.0))
    return np.where(slipping, slip_part, T_fl * share)
