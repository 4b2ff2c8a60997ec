"""The experiments of the staged identification (thesis section 3.3.2 and 4.1).

Each stage is one experiment on the rig, one model of it, the measured signal the
performance index compares and the parameters it frees:

=========  ============================================  ========  =====================
stage      experiment and model                          signal    free by default
=========  ============================================  ========  =====================
upper      upper disc disconnected from the string:      theta_u   k_m, T_su, dT_su,
           J_u dw_u/dt + T_fu(w_u) = k_m u  (3.10),                 b_u, db_u  (3.28);
           T_fu (3.26); index (3.27)                               J_u known (3.24)
lower      string connected, lower disc laterally        theta_l,  k_theta, J_A, T_sla,
           fixed, no normal force on the brake: (3.29)   theta_u   b_la  (3.33), (3.34)
           with the bearing friction only (3.31); (3.32)
friction   the same with the brake applied (4.1): the    theta_l   T_sl, T_cl, omega_sl,
           lower law of the config; index (3.32)                   delta_sl, b_l  (4.2)
lateral    lower disc released: the full model (3.17);   r         e, m_t, k_lat, b_lat
           J_C = J_A - e^2 m_r kept by (3.23); (3.35)              (3.37); m_r weighed
=========  ============================================  ========  =====================

Without a stage, the config's own model is fitted and the signals follow from the
free parameters (theta_u for the upper part, theta_l for the string and lower disc, r
for the lateral parameters).

Why m_r is not free by default in the lateral stage (the thesis fits e, m_r, m_t, k and
b): r sees the unbalance through m_r e and the lateral inertia through m_r + m_t; m_r
alone enters only through m_r e^2 in the disc inertia (0.6 % of J_C), so from r the fit
cannot tell m_r from e and m_t (correlations above 0.9999 on a 30 s virtual record).
The rotating mass is weighed, as the thesis does for the start values; ``--free``
with m_r is still possible and is then reported as not identifiable if it is.

Why the lower stage compares theta_u as well as theta_l (the thesis's index (3.32) is
theta_l alone): the lower-disc equation J_A dw_l/dt = -k_theta alpha - T_fla(w_l) is
unchanged when k_theta, J_A, T_sla and b_la are all multiplied by one factor, so theta_l
fixes that common scale only weakly, through the string's small back-action on the heavy,
strongly damped upper disc. The same run's theta_u (the upper part known from stage 1)
shows the string torque k_theta alpha directly (on a 30 s virtual record the errors drop
from about 0.1 % with theta_l alone to 0.01-0.03 %).

The upper stage has its own exact simulator, :func:`simulate_upper`: with the voltage
piecewise constant, (3.10) is linear between friction events, so each slip phase is an
exponential in closed form and a stick phase lasts until the voltage changes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from drill_sim.model.friction import law_class, law_names, upper_friction
from drill_sim.model.parameters import PARAMETERS, RigParameters

# the upper law's own parameters are those of the default law (3.26)
UPPER_NAMES = ("J_u", "k_m") + law_class("upper", PARAMETERS["upper_friction_law"].default
                                         ).parameter_names()
STRING_NAMES = ("k_theta", "J_A")
BEARING_NAMES = ("T_sla", "b_la")
LATERAL_NAMES = ("e", "m_r", "m_t", "k_lat", "b_lat", "J_C")


class _LawNames(Mapping):
    """Lower law name -> the numeric parameters it reads (the fittable ones), read from
    the friction registry when asked, so a law registered later is fittable too."""

    def __getitem__(self, name: str) -> tuple[str, ...]:
        if name not in law_names("lower"):
            raise KeyError(name)
        return tuple(n for n in law_class("lower", name).parameter_names()
                     if PARAMETERS[n].kind == "float")

    def __iter__(self):
        return iter(law_names("lower"))

    def __len__(self) -> int:
        return len(law_names("lower"))


LAW_NAMES = _LawNames()
FITTABLE = UPPER_NAMES + STRING_NAMES + LATERAL_NAMES + LAW_NAMES["stribeck"] + BEARING_NAMES
# sign constraints from the parameter metadata (PARAMETERS[n].bound)
POSITIVE = {n for n in FITTABLE if PARAMETERS[n].bound == "> 0"}
# magnitudes used to scale a parameter whose start value is 0
TYPICAL = {n: info.typical for n, info in PARAMETERS.items() if info.typical is not None}


def lower_bound(name: str) -> float:
    """Least value of a fitted parameter scaled by its start value: 1e-3 (1/1000 of the
    start) if it must be > 0, 0 if >= 0 (friction levels, damping), -inf if signed."""
    bound = PARAMETERS[name].bound
    return 1e-3 if bound == "> 0" else 0.0 if bound == ">= 0" else -np.inf


class EstimationError(ValueError):
    """Unusable estimation input (names, data, start); the message names the bad value."""


@dataclass(frozen=True)
class Stage:
    """One experiment of section 3.3.2: its model, compared signals and free parameters.

    ``model`` is ``upper`` (3.10), ``bearing`` (3.29: torsional, brake off), ``torsional``
    (4.1) or ``full`` (3.17)/(5.1). ``tie_J_C`` keeps J_A = J_C + m_r e^2 fixed (3.23).
    """

    name: str
    reference: str
    model: str
    signals: tuple[str, ...]
    default_free: tuple[str, ...]
    tie_J_C: bool = False

    def allowed(self, params: RigParameters) -> tuple[str, ...]:
        """Parameters that enter this stage's model (the others cannot be fitted here)."""
        return allowed_names(self.model, params.friction_law)


STAGES = {
    "upper": Stage("upper", "section 3.3.2 step 1: (3.10), (3.26), index (3.27)", "upper",
                   ("theta_u",), ("k_m", "T_su", "dT_su", "b_u", "db_u")),
    "lower": Stage("lower", "section 3.3.2 step 2: (3.29), (3.31), index (3.32) + theta_u",
                   "bearing", ("theta_l", "theta_u"), ("k_theta", "J_A", "T_sla", "b_la")),
    "friction": Stage("friction", "section 4.1: (4.1), (4.2), index (3.32)", "torsional",
                      ("theta_l",), LAW_NAMES["stribeck"]),
    "lateral": Stage("lateral", "section 3.3.2 step 3: (3.17), (3.23), index (3.35)", "full",
                     ("r",), ("e", "m_t", "k_lat", "b_lat"), tie_J_C=True),
}
STAGE_ORDER = ("upper", "lower", "friction", "lateral")


def allowed_names(model: str, friction_law: str) -> tuple[str, ...]:
    """Parameters that enter the dynamics of ``model`` with the given lower law."""
    if model == "upper":
        return UPPER_NAMES
    if model == "bearing":
        return UPPER_NAMES + STRING_NAMES + BEARING_NAMES
    law = LAW_NAMES[friction_law]
    if model == "torsional":
        return UPPER_NAMES + STRING_NAMES + law
    return UPPER_NAMES + ("k_theta",) + LATERAL_NAMES + law


def signals_for(names, model: str) -> tuple[str, ...]:
    """The signals that see the free ``names`` (a fit without a stage)."""
    out = []
    if any(n in UPPER_NAMES for n in names):
        out.append("theta_u")
    if any(n not in UPPER_NAMES for n in names):
        out.append("theta_l")
    if model == "full" and any(n in LATERAL_NAMES for n in names):
        out.append("r")
    return tuple(out)


def stage_parameters(stage_model: str, params: RigParameters) -> RigParameters:
    """The parameters of the stage's experiment: brake off for ``bearing`` (3.29).

    With no normal force on the brake the lower friction is the bearing friction
    (3.31) alone: the Coulomb + viscous law with T_sl = T_sla, b_l = b_la.
    """
    if stage_model == "bearing":
        return params.replace(model="torsional", friction_law="coulomb_viscous",
                              T_sl=params.T_sla, b_l=params.b_la)
    return params


# what each stage leaves estimated, in the order of section 3.3.2 / 4.1
STAGE_RESULTS = {
    "upper": UPPER_NAMES,
    "lower": STRING_NAMES + BEARING_NAMES,
    "friction": ("friction_law", "nn_T", "nn_w") + LAW_NAMES["stribeck"],
}


def carry_over(fitted: RigParameters, template: RigParameters,
               stage: str = "lateral") -> RigParameters:
    """Start values of ``stage``: ``template`` with the results of the stages before it.

    Copies from ``fitted`` what the earlier stages estimate (:data:`STAGE_RESULTS`: the
    upper part before ``lower``, also the string and bearings before ``friction``, also
    the lower law before ``lateral``); the template keeps its own start values of the
    stage's parameters. For a full-model template J_C is set from the fitted J_A by
    (3.23) with the template's (starting) e and m_r.
    """
    if stage not in STAGE_ORDER:
        raise EstimationError(f"unknown stage {stage!r} (stages: {', '.join(STAGE_ORDER)})")
    earlier = STAGE_ORDER[:STAGE_ORDER.index(stage)]
    names = [n for st in earlier for n in STAGE_RESULTS[st]]
    values = {n: getattr(fitted, n) for n in names if n != "J_A"}
    if "J_A" in names:
        J_A = fitted.J_A_eff if fitted.model == "torsional" else fitted.J_C + fitted.m_r * \
            fitted.e ** 2
        values["J_A"] = J_A
        if template.model == "full":
            values["J_C"] = J_A - template.e ** 2 * template.m_r
    return template.replace(**values)


# -------------------------------------------------------- the upper part alone (3.10)
def _h(x):
    """1 - exp(-x)."""
    return -np.expm1(-x)


def _g(x):
    """x - (1 - exp(-x)), accurate for small x."""
    x = np.asarray(x, dtype=float)
    small = x < 1e-4
    xs = np.where(small, x, 0.0)
    series = xs * xs * (0.5 - xs / 6.0 + xs * xs / 24.0)
    return np.where(small, series, x + np.expm1(-np.where(small, 1.0, x)))


def simulate_upper(params: RigParameters, t_u, u, t, theta0: float = 0.0,
                   omega0: float = 0.0) -> np.ndarray:
    """theta_u(t) of the upper part alone, (3.10) with the friction (3.26), in closed form.

    ``t_u``, ``u``: piecewise-constant voltage (u[i] from t_u[i], V, saturated at the
    amplifier limit); ``t``: increasing sample times >= t_u[0], s. In slip with sign s,
    J_u dw/dt = k_m u - c_s - d_s w with c_+ = T_su + dT_su, d_+ = b_u + db_u, c_- =
    -T_su + dT_su, d_- = b_u - db_u: w relaxes exponentially with time constant
    J_u / d_s. At w = 0 the disc sticks while k_m u lies in [c_-, c_+] (3.18), so a
    stick phase lasts until the voltage leaves that interval.
    """
    p = params
    J, km = p.J_u, p.k_m
    up = upper_friction(p)
    c = {s: up.offset(s) for s in (1, -1)}
    d = {s: max(up.slope_of(s), 1e-12) for s in (1, -1)}
    t_u = np.asarray(t_u, dtype=float)
    u = np.clip(np.asarray(u, dtype=float), -p.voltage_limit, p.voltage_limit)
    t = np.asarray(t, dtype=float)
    t_end = t[-1] if t.size else t_u[0]
    # pieces: (start, theta0, omega0, a = F/J, tau = J/d, slipping)
    starts, th0s, w0s, accs, taus, slips = [], [], [], [], [], []
    theta, w = float(theta0), float(omega0)
    bounds = np.append(t_u, max(t_end, t_u[-1]) + 1.0)
    for i in range(t_u.size):
        t0, t1 = bounds[i], bounds[i + 1]
        if t0 > t_end:
            break
        torque = km * u[i]
        while t0 < t1:
            s = 1 if w > 0 else (-1 if w < 0 else 0)
            if s == 0:  # at rest: stick (3.18) or start slipping with the torque's sign
                if c[-1] <= torque <= c[1]:
                    starts.append(t0)
                    th0s.append(theta)
                    w0s.append(0.0)
                    accs.append(0.0)
                    taus.append(1.0)
                    slips.append(False)
                    break
                s = 1 if torque > c[1] else -1
            tau = J / d[s]
            a = (torque - c[s]) / J           # acceleration from rest, rad/s^2
            w_inf = a * tau
            starts.append(t0)
            th0s.append(theta)
            w0s.append(w)
            accs.append(a)
            taus.append(tau)
            slips.append(True)
            # speed reaches 0 if the asymptote has the other sign
            t_zero = math.inf
            if w_inf * s < 0:
                t_zero = t0 + tau * math.log1p(w / -w_inf)
            if t_zero < t1:
                x = (t_zero - t0) / tau
                theta += w * tau * float(_h(x)) + a * tau * tau * float(_g(x))
                w = 0.0
                t0 = t_zero
                continue
            x = (t1 - t0) / tau
            theta += w * tau * float(_h(x)) + a * tau * tau * float(_g(x))
            w = w * math.exp(-x) + w_inf * float(_h(x))
            break
    starts = np.array(starts)
    k = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, starts.size - 1)
    th0, w0 = np.array(th0s)[k], np.array(w0s)[k]
    a, tau, slip = np.array(accs)[k], np.array(taus)[k], np.array(slips)[k]
    x = (t - starts[k]) / tau
    return np.where(slip, th0 + w0 * tau * _h(x) + a * tau * tau * _g(x), th0)


__all__ = ["Stage", "STAGES", "STAGE_ORDER", "EstimationError", "FITTABLE", "UPPER_NAMES",
           "LATERAL_NAMES", "LAW_NAMES", "allowed_names", "signals_for", "stage_parameters",
           "carry_over", "STAGE_RESULTS", "simulate_upper", "POSITIVE", "TYPICAL",
           "lower_bound"]
