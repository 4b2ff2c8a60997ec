"""Small models with known periodic orbits, shaped like the rig models so that the
event-driven Simulator and the shooting code run on them unchanged: the mass on a belt
(Leine & Nijmeijer 2004) and the Hopf normal form, whose orbits and multipliers are known
in closed form. Slot ``omega_u`` is a frozen dummy (declared in
``frozen``), ``theta_u`` a cyclic dummy."""

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class _Interval:
    lo: float
    hi: float


@dataclass(frozen=True)
class _Params:
    lateral_fixed: bool = True


class _Known:
    closed_form_stick = False
    has_lateral = False
    state_names = ("theta_u", "alpha", "omega_u", "omega_l")
    THETA_U, ALPHA, OMEGA_U, OMEGA_L = 0, 1, 2, 3
    frozen = (2,)
    n = 4
    params = _Params()
    upper = _Interval(-1.0, 1.0)      # the dummy upper disc stays stuck (holding torque 0)

    def upper_holding_torque(self, alpha, u):
        return 0.0

    def state_scale(self):
        return np.ones(4)

    def rest_state(self):
        return np.zeros(4)


class HopfNormalForm(_Known):
    """z' = (mu + i omega) z - |z|^2 z with z = alpha + i (omega_l - offset): a circle of
    radius sqrt(mu), period 2 pi / omega, nontrivial multiplier exp(-4 pi mu / omega).
    The offset keeps omega_l > 0, so no speed event ever happens."""

    def __init__(self, mu: float, omega: float, offset: float = 10.0):
        self.mu, self.omega, self.offset = mu, omega, offset
        self.lower = _Interval(-1.0, 1.0)

    def lower_holding_torque(self, y, u, s_u, fixed=True):
        return 0.0

    def rhs(self, y, u, s_u, s_l, fixed=True):
        x, w = y[1], y[3] - self.offset
        r2 = x * x + w * w
        return (0.0, self.mu * x - self.omega * w - r2 * x, 0.0,
                self.omega * x + self.mu * w - r2 * w)


class BeltOscillator(_Known):
    """Mass m on a belt moving at v_b, spring k to the wall, Coulomb friction with static
    level mu_s N and sliding level mu_d N. alpha = x (m), omega_l = relative speed
    v - v_b (m/s); the friction force is the 'lower friction torque'."""

    def __init__(self, m=1.0, k=4.0, v_b=0.5, F_s=1.0, F_d=0.6):
        self.m, self.k, self.v_b, self.F_s, self.F_d = m, k, v_b, F_s, F_d
        self.lower = _Interval(-F_s, F_s)

    # known answers (closed form)
    @property
    def delta(self):
        return (self.F_s - self.F_d) / self.k

    @property
    def omega(self):
        return math.sqrt(self.k / self.m)

    def stick_time(self):
        return 2 * self.delta / self.v_b

    def slip_time(self):
        return (math.pi + 2 * math.atan(self.v_b / (self.omega * self.delta))) / self.omega

    def lower_holding_torque(self, y, u, s_u, fixed=True):
        return -self.k * y[1]          # keeps d(v_rel)/dt = 0

    def rhs(self, y, u, s_u, s_l, fixed=True):
        x, vr = y[1], y[3]
        dv = 0.0 if s_l == 0 else (-self.k * x - s_l * self.F_d) / self.m
        return (0.0, vr + self.v_b, 0.0, dv)


class RepellingCycle(_Known):
    """z' = i omega z + mu z (|z|^2 - 1) / (1 + |z|^4) with z = alpha + i (omega_l -
    offset): the unit circle is an unstable limit cycle (period 2 pi / omega, radial
    multiplier exp(2 pi mu / omega), e.g. 1.0e6 for mu = 2.2, omega = 1); inside it the
    orbits spiral into the origin, outside they grow without blowing up."""

    def __init__(self, mu: float, omega: float, offset: float = 10.0):
        self.mu, self.omega, self.offset = mu, omega, offset
        self.lower = _Interval(-1.0, 1.0)

    def multiplier(self) -> float:
        return math.exp(2 * math.pi * self.mu / self.omega)

    def lower_holding_torque(self, y, u, s_u, fixed=True):
        return 0.0

    def rhs(self, y, u, s_u, s_l, fixed=True):
        x, w = y[1], y[3] - self.offset
        r2 = x * x + w * w
        g = self.mu * (r2 - 1.0) / (1.0 + r2 * r2)
        return (0.0, g * x - self.omega * w, 0.0, self.omega * x + g * w)


class Isola(_Known):
    """z' = i omega z - ((|z| - c)^2 + u^2 - R^2) z with z = alpha + i (omega_l - offset):
    for |u| < R two circular orbits, radius c +- sqrt(R^2 - u^2) (the outer one stable),
    period 2 pi / omega, joined at the folds u = +-R: the orbits form a closed loop in
    (u, radius), which a continuation goes around and comes back onto."""

    def __init__(self, R: float = 1.0, c: float = 2.0, omega: float = 2.0,
                 offset: float = 10.0):
        self.R, self.c, self.omega, self.offset = R, c, omega, offset
        self.lower = _Interval(-1.0, 1.0)

    def radii(self, u: float) -> tuple[float, float]:
        d = math.sqrt(self.R ** 2 - u * u)
        return self.c - d, self.c + d

    def lower_holding_torque(self, y, u, s_u, fixed=True):
        return 0.0

    def rhs(self, y, u, s_u, s_l, fixed=True):
        x, w = y[1], y[3] - self.offset
        rho = (x * x + w * w) ** 0.5
        g = (rho - self.c) ** 2 + u * u - self.R ** 2
        return (0.0 * x, -self.omega * w - g * x, 0.0 * x, self.omega * x - g * w)


class DoublingTorus(_Known):
    """A circle of period T = 2 pi / omega (radius 1 in the (alpha, omega_l - offset)
    plane, Z = omega_u - offset_u = 0) around which the normal plane (r = rho - 1, Z)
    turns by half a turn per revolution (a Moebius band). In the frame turning with it,
    a' = (u - a^2 - b^2) a, b' = -b: the circle's multipliers are -exp(u T) and -exp(-T),
    a period doubling at u = 0; for u > 0 the doubled orbit a = +-sqrt(u), b = 0 has
    period 2 T, and its two signs are one orbit shifted by T. Continued in u down to 0,
    the doubled branch meets the circle run twice and turns onto its shifted copy. All
    speeds stay positive: no events."""

    frozen = ()

    def __init__(self, omega: float = 2 * math.pi, offset: float = 10.0,
                 offset_u: float = 10.0):
        self.omega, self.offset, self.offset_u = omega, offset, offset_u
        self.lower = _Interval(-1.0, 1.0)

    def doubled_state(self, u: float) -> np.ndarray:
        """A point of the doubled orbit at u > 0 (theta = 0: r = a, Z = 0)."""
        return np.array([0.0, 1.0 + math.sqrt(u), self.offset_u, self.offset])

    def lower_holding_torque(self, y, u, s_u, fixed=True):
        return 0.0

    def rhs(self, y, u, s_u, s_l, fixed=True):
        X, Z, Y = y[1], y[2] - self.offset_u, y[3] - self.offset
        rho = (X * X + Y * Y) ** 0.5
        c, s = X / rho, Y / rho
        r = rho - 1.0
        d11, d22 = u - r * r - Z * Z, -1.0
        mean, half = 0.5 * (d11 + d22), 0.5 * (d11 - d22)
        # R(theta/2) diag(d11, d22) R(-theta/2), plus the half-turn of the frame
        rdot = (mean + half * c) * r + half * s * Z - 0.5 * self.omega * Z
        zdot = half * s * r + (mean - half * c) * Z + 0.5 * self.omega * r
        return (0.0 * X, rdot * c - rho * self.omega * s, zdot,
                rdot * s + rho * self.omega * c)
