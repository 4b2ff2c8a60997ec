"""Control laws of the rig, in a registry: encoder angles in, motor voltage out.

A law is what a controller of the real rig can run: every ``period`` seconds it reads
the two encoder angles ``theta_u``, ``theta_l`` (rad, quantised as section 3.1 says;
no speeds: it differentiates them itself) and returns the motor voltage (V) that acts
from the next sample on (a zero-order hold, as the amplifier holds it). It has
tunables (the set-point and the gains: :class:`Tunable`, SI units) that can change
while it runs, and a :meth:`ControlLaw.reset` back to its initial state. The same
object runs in-process (:mod:`drill_sim.control.closed_loop`) and over ROS (the
``controller`` node of drill_rig), so a loop tuned offline behaves the same over topics.

    law = make_controller("pi_speed", period=0.001, setpoint=5.0)
    u = law.step(t, theta_u, theta_l)        # V, for the next period

Adding a law is one class and one registration (:func:`register_controller`), like
the friction laws of :mod:`drill_sim.model.friction`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drill_sim.model.inputs import InputError


@dataclass(frozen=True)
class Tunable:
    """One tunable of a law: its name, default, unit, meaning and allowed range."""

    name: str
    default: float
    unit: str
    doc: str
    minimum: float = -math.inf
    maximum: float = math.inf

    def check(self, value, law: str) -> float:
        """``value`` as a float, or InputError naming the law, the tunable and the value."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise InputError(f"{law}.{self.name} = {value!r}: not a number") from None
        value = float(value)
        if not (math.isfinite(value) and self.minimum <= value <= self.maximum):
            raise InputError(f"{law}.{self.name} = {value!r} {self.unit}: must be a finite "
                             f"number in [{self.minimum:g}, {self.maximum:g}]")
        return value


class EncoderSpeed:
    """Speed from successive encoder angles: the backward difference through a first-
    order low-pass of cut-off ``cutoff_hz`` (the difference of quantised angles at 1 kHz
    jumps by a whole count, 2*pi/40000 rad / 1 ms = 0.16 rad/s for the lower disc).
    The first call gives 0 (no difference yet)."""

    def __init__(self, period: float, cutoff_hz: float) -> None:
        self.period = period
        self.cutoff_hz = cutoff_hz
        self.reset()

    @property
    def cutoff_hz(self) -> float:
        return self._cutoff

    @cutoff_hz.setter
    def cutoff_hz(self, hz: float) -> None:
        self._cutoff = hz
        self._a = math.exp(-2.0 * math.pi * hz * self.period)

    def reset(self) -> None:
        self._last: float | None = None
        self.value = 0.0

    def update(self, angle: float) -> float:
        """The speed estimate after the new angle ``angle`` (rad), rad/s."""
        if self._last is not None:
            raw = (angle - self._last) / self.period
            self.value = self._a * self.value + (1.0 - self._a) * raw
        self._last = angle
        return self.value


class SetpointRamp:
    """The set-point a law follows: moves to ``target`` at ``rate`` (units/s) one sample
    period at a time (rate 0: jumps), as a top drive ramps its speed; starts at 0."""

    def __init__(self, period: float) -> None:
        self.period = period
        self.value = 0.0

    def update(self, target: float, rate: float) -> float:
        r = self.value
        if rate == 0.0:
            r = target
        else:
            dr = rate * self.period
            r = min(r + dr, target) if r < target else max(r - dr, target)
        self.value = r
        return r


#: the plant signals a law's continuous-time form reads (the torsional reduced state:
#: alpha = theta_l - theta_u, the twist with the sign of the models, and the two speeds)
LINEAR_INPUTS = ("alpha", "omega_u", "omega_l")


@dataclass(frozen=True)
class LinearLaw:
    """A law's continuous-time form (its sample period -> 0, no saturation)::

        d(xc)/dt = A xc + B y + E r,    u = C xc + D y + F r

    xc: the law's states (``state_names``), y: the plant signals :data:`LINEAR_INPUTS`,
    r: the set-point (rad/s), u: V. What the closed-loop analysis
    (:mod:`drill_sim.control.analysis`) augments the plant's state vector with."""

    state_names: tuple[str, ...]
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    E: np.ndarray
    F: float


class ControlLaw:
    """What every law offers (see the module docstring).

    Class attributes: ``name`` (the registry key), ``reference`` (where the law comes
    from), ``tunables`` (:class:`Tunable` rows). Instances: ``period`` (s), ``limit``
    (V: the amplifier's ``voltage_limit``; a law saturates its own output there and
    stops integrating beyond it), and one attribute per tunable.
    """

    name = ""
    reference = ""
    tunables: tuple[Tunable, ...] = ()

    def __init__(self, period: float, limit: float = 5.0, **values) -> None:
        period = float(period)
        if not (math.isfinite(period) and period > 0):
            raise InputError(f"{self.name}: period = {period!r} s must be a positive number")
        limit = float(limit)
        if not (math.isfinite(limit) and limit > 0):
            raise InputError(f"{self.name}: limit = {limit!r} V must be a positive number")
        self.period = period
        self.limit = limit
        for row in self.tunables:
            setattr(self, row.name, row.default)
        self.set(**values)
        self.reset()

    def values(self) -> dict[str, float]:
        """The current value of every tunable."""
        return {row.name: getattr(self, row.name) for row in self.tunables}

    def set(self, **values) -> None:
        """Change tunables by name (all or none: InputError names the first bad one)."""
        rows = {row.name: row for row in self.tunables}
        checked = {}
        for name, value in values.items():
            if name not in rows:
                raise InputError(f"{self.name}: unknown tunable {name!r} = {value!r} "
                                 f"(known: {', '.join(rows)})")
            checked[name] = rows[name].check(value, self.name)
        for name, value in checked.items():
            setattr(self, name, value)
        self._changed(set(checked))

    def _changed(self, names: set[str]) -> None:
        """Hook: tunables ``names`` were set (derived quantities follow)."""

    def reset(self) -> None:  # pragma: no cover - every law overrides it
        raise NotImplementedError

    def step(self, t: float, theta_u: float, theta_l: float) -> float:  # pragma: no cover
        """The voltage (V) for the next period after the sample at time ``t`` (s)."""
        raise NotImplementedError

    def linear(self) -> LinearLaw:  # pragma: no cover - every law overrides it
        """The continuous-time form at the current tunables (:class:`LinearLaw`)."""
        raise NotImplementedError

    def saturate(self, u: float) -> float:
        return min(max(u, -self.limit), self.limit)


_REGISTRY: dict[str, type[ControlLaw]] = {}


def register_controller(cls: type[ControlLaw]) -> type[ControlLaw]:
    """Make ``cls`` selectable by its ``name`` (usable as a decorator)."""
    if not issubclass(cls, ControlLaw):
        raise TypeError(f"controller {cls.__name__}: expected a ControlLaw subclass")
    if not cls.name or cls.name in _REGISTRY:
        raise ValueError(f"controller name {cls.name!r} is empty or already registered")
    _REGISTRY[cls.name] = cls
    return cls


def controller_names() -> tuple[str, ...]:
    """Names of the registered control laws, in order."""
    return tuple(_REGISTRY)


def controller_class(name: str) -> type[ControlLaw]:
    try:
        return _REGISTRY[name]
    except KeyError:
        raise InputError(f"unknown controller {name!r} (known: "
                         f"{', '.join(_REGISTRY)})") from None


def make_controller(name: str, period: float, limit: float = 5.0, **values) -> ControlLaw:
    """The law ``name`` at sample period ``period`` (s), output limit ``limit`` (V),
    tunables from ``values`` (the rest at their defaults)."""
    return controller_class(name)(period, limit, **values)


@register_controller
class PISpeed(ControlLaw):
    """PI control of the upper-disc speed, what a drilling rig's top drive does::

        u = kp (b r - omega_u) + ki integral(r - omega_u)

    r: the set-point ramped at ``ramp`` rad/s^2 (0: a step, :class:`SetpointRamp`);
    b: the set-point ``weight`` of the proportional term (1: the textbook PI, 0: the
    set-point acts through the integral only, a two-degree-of-freedom PI); omega_u from
    the upper encoder (:class:`EncoderSpeed`); the integral frozen while the output
    saturates (anti-windup by conditional integration).

    Tuned as a torsional absorber (the "SoftSpeed" idea, Kyllingstad & Nessjoen 2009,
    SPE/IADC 119660: the top drive's speed controller tuned so that it absorbs the
    string's torsional mode instead of reflecting it). With a voltage-driven motor the
    upper disc is a damper of b_u (the back-EMF, table 4.1: 2.42 N m s/rad, forty times
    the string's impedance sqrt(k_theta J_l)), which pins the top of the string; a
    negative kp cancels most of it (net damping b_u + k_m kp), and ki = J_u w_s^2 / k_m
    puts the resonance of the upper disc on the string's frequency w_s = sqrt(k_theta /
    J_l), where the drive then yields to the string like a damper. The defaults are that
    tuning for the torsional configuration (docs/control.md).
    """

    name = "pi_speed"
    reference = "top-drive speed control (PI), e.g. Kyllingstad & Halsey 1988"
    tunables = (
        Tunable("setpoint", 0.0, "rad/s", "upper-disc speed set-point"),
        Tunable("ramp", 1.0, "rad/s^2", "set-point ramp rate (0: step)", 0.0, 1e6),
        Tunable("kp", -0.454, "V s/rad", "proportional gain on the speed error", -1e3, 1e3),
        Tunable("ki", 0.2, "V/rad", "integral gain on the speed error", 0.0, 1e3),
        Tunable("weight", 0.0, "-", "set-point weight b of the proportional term", 0.0, 1.0),
        Tunable("cutoff_hz", 20.0, "Hz", "low-pass cut-off of the speed estimate",
                1e-3, 1e4),
    )

    def reset(self) -> None:
        self.speed_u = EncoderSpeed(self.period, self.cutoff_hz)
        self.integral = 0.0
        self.ramped = SetpointRamp(self.period)

    def _changed(self, names: set[str]) -> None:
        if "cutoff_hz" in names and hasattr(self, "speed_u"):
            self.speed_u.cutoff_hz = self.cutoff_hz

    def linear(self) -> LinearLaw:
        """States [w (speed estimate), z (integral)]: w' = a (omega_u - w),
        z' = r - w, u = kp (b r - w) + ki z, a = 2 pi cutoff_hz."""
        a = 2.0 * math.pi * self.cutoff_hz
        return LinearLaw(("speed_estimate", "integral"),
                         A=np.array([[-a, 0.0], [-1.0, 0.0]]),
                         B=np.array([[0.0, a, 0.0], [0.0, 0.0, 0.0]]),
                         C=np.array([-self.kp, self.ki]), D=np.zeros(3),
                         E=np.array([0.0, 1.0]), F=self.kp * self.weight)

    def step(self, t: float, theta_u: float, theta_l: float) -> float:
        r = self.ramped.update(self.setpoint, self.ramp)
        w = self.speed_u.update(theta_u)
        e = r - w
        u = self.kp * (self.weight * r - w) + self.ki * self.integral
        out = self.saturate(u)
        if out == u or (u > 0) != (e > 0):    # integrate unless it winds further up
            self.integral += e * self.period
        return out


class _Lowpass:
    """First-order low-pass of cut-off ``hz`` at sample period ``period``, the discrete
    form exp(-2 pi hz period) of d(y)/dt = 2 pi hz (x - y); starts at 0."""

    def __init__(self, period: float, hz: float) -> None:
        self.period = period
        self.hz = hz
        self.value = 0.0

    @property
    def hz(self) -> float:
        return self._hz

    @hz.setter
    def hz(self, hz: float) -> None:
        self._hz = hz
        self._a = math.exp(-2.0 * math.pi * hz * self.period)

    def update(self, x: float) -> float:
        self.value = self._a * self.value + (1.0 - self._a) * x
        return self.value


@register_controller
class SoftTorque(ControlLaw):
    """"Soft torque" rotary control (Jansen & van den Steen 1995, "Active damping of
    self-excited torsional vibrations in oil well drillstrings", J. Sound Vib. 179(4)):
    the top drive's PI speed loop (:class:`PISpeed`) gets the measured string torque
    fed back through a high-pass filter onto its speed set-point, so the top drive
    yields to torque fluctuations like a damper of impedance ``impedance`` at the top
    of the string instead of a fixed speed (which reflects the torsional waves back)::

        T      = k_theta (theta_u - theta_l)                   string torque, N m
        T_hp   = T - LP_{hp_hz}(T)                             its fluctuation
        w_ref  = r - T_hp / impedance                          speed set-point, rad/s
        u      = kp (w_ref - omega_u) + ki integral(w_ref - omega_u)

    r ramps to ``setpoint`` at ``ramp`` rad/s^2 (0: a step), as a top drive ramps up;
    omega_u comes from the upper encoder (:class:`EncoderSpeed`), the torque from the
    twist of the two encoder angles (no differentiation). The integral is frozen while
    the output saturates. Matched impedance sqrt(k_theta J_l) absorbs the string's
    torsional mode; the defaults are the tuning of docs/control.md.
    """

    name = "soft_torque"
    reference = ("Jansen & van den Steen 1995, J. Sound Vib. 179(4):647-668 (soft torque "
                 "rotary system)")
    tunables = (
        Tunable("setpoint", 0.0, "rad/s", "speed set-point of the top drive (upper disc)"),
        Tunable("ramp", 0.0, "rad/s^2", "set-point ramp rate (0: step)", 0.0, 1e6),
        Tunable("kp", 1.0, "V s/rad", "proportional gain on the speed error", 0.0, 1e3),
        Tunable("ki", 0.5, "V/rad", "integral gain on the speed error", 0.0, 1e3),
        Tunable("impedance", 0.06, "N m s/rad", "top-drive impedance the torque feedback "
                "emulates (the feedback gain is 1/impedance)", 1e-6, 1e6),
        Tunable("k_theta", 0.0775, "N m/rad", "string stiffness (torque from the twist)",
                0.0, 1e6),
        Tunable("hp_hz", 0.05, "Hz", "high-pass cut-off of the torque feedback", 0.0, 1e4),
        Tunable("cutoff_hz", 20.0, "Hz", "low-pass cut-off of the speed estimate",
                1e-3, 1e4),
    )

    def reset(self) -> None:
        self.speed_u = EncoderSpeed(self.period, self.cutoff_hz)
        self.torque_lp = _Lowpass(self.period, self.hp_hz)
        self.integral = 0.0
        self.ramped = SetpointRamp(self.period)

    def _changed(self, names: set[str]) -> None:
        if not hasattr(self, "speed_u"):
            return
        if "cutoff_hz" in names:
            self.speed_u.cutoff_hz = self.cutoff_hz
        if "hp_hz" in names:
            self.torque_lp.hz = self.hp_hz

    def linear(self) -> LinearLaw:
        """States [w (speed estimate), l (torque low-pass), z (integral)], with
        T = -k_theta alpha, w_ref = r - (T - l) / impedance: w' = a (omega_u - w),
        l' = h (T - l), z' = w_ref - w, u = kp (w_ref - w) + ki z (a, h: 2 pi times the
        cut-offs)."""
        a, h = 2.0 * math.pi * self.cutoff_hz, 2.0 * math.pi * self.hp_hz
        g = self.k_theta / self.impedance          # w_ref = r + g alpha + l / impedance
        q = 1.0 / self.impedance
        return LinearLaw(("speed_estimate", "torque_lowpass", "integral"),
                         A=np.array([[-a, 0.0, 0.0], [0.0, -h, 0.0], [-1.0, q, 0.0]]),
                         B=np.array([[0.0, a, 0.0], [-h * self.k_theta, 0.0, 0.0],
                                     [g, 0.0, 0.0]]),
                         C=np.array([-self.kp, self.kp * q, self.ki]),
                         D=np.array([self.kp * g, 0.0, 0.0]),
                         E=np.array([0.0, 0.0, 1.0]), F=self.kp)

    def step(self, t: float, theta_u: float, theta_l: float) -> float:
        torque = self.k_theta * (theta_u - theta_l)
        fluctuation = torque - self.torque_lp.update(torque)
        w_ref = self.ramped.update(self.setpoint, self.ramp) - fluctuation / self.impedance
        e = w_ref - self.speed_u.update(theta_u)
        u = self.kp * e + self.ki * self.integral
        out = self.saturate(u)
        if out == u or (u > 0) != (e > 0):
            self.integral += e * self.period
        return out


__all__ = ["ControlLaw", "EncoderSpeed", "LINEAR_INPUTS", "LinearLaw", "PISpeed", "SetpointRamp",
           "SoftTorque", "Tunable", "controller_class", "controller_names", "make_controller",
           "register_controller"]
