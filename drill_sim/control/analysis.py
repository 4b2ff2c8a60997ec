"""The closed loop's equilibria, their stability, Hopf points and stick-slip attractors.

The controller's states join the plant's state vector: with the law's continuous-time
form (:meth:`~drill_sim.control.laws.ControlLaw.linear`,
``xc' = A xc + B y + E r``, ``u = C xc + D y + F r``, y = (alpha, omega_u, omega_l)),
an equilibrium of the loop is a rotating equilibrium of the plant (both discs at one
speed omega, the twist alpha_eq(omega) of (4.5), the voltage u(omega) that holds it,
:func:`~drill_sim.equilibria.branches.voltage_of_speed`) with controller states at
rest that produce exactly that voltage. Its stability is that of the augmented
Jacobian at slip (theorem 2.1 on the slip field, as :mod:`drill_sim.equilibria.stability`
does for the open loop)::

    J = [[J_p + b D S, b C],        J_p: the plant's Jacobian (2.9) at the equilibrium,
         [B S,         A  ]]        b = d f / d u, S picks y from the plant's state

Along a parameter (the set-point or a gain) a sign change of the real part of the
critical pair is a Hopf point, located by Brent's method. The stick-slip limit cycles
are not smooth orbits of this field: they are found by simulating the sampled loop
(:func:`~drill_sim.control.closed_loop.run_closed_loop` on :class:`RigPlant`, the same
quantised encoders as over ROS) from rest and classing the last window
(:meth:`~drill_sim.control.closed_loop.ClosedLoopRun.assess`). The map over two
parameters (figure 5.15's layout) combines both: ``stable`` (stable equilibrium, the run
from rest reaches it), ``both`` (stable equilibrium, but the run from rest ends in
stick-slip: coexistence), ``stick_slip`` (unstable equilibrium, the run sticks),
``unstable`` (unstable equilibrium, the run does not stick: another oscillation).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq, fsolve

from drill_sim.control.closed_loop import (
    ASSESS_BAND,
    ASSESS_WINDOW,
    Assessment,
    run_closed_loop,
)
from drill_sim.control.laws import LINEAR_INPUTS, ControlLaw
from drill_sim.equilibria.branches import equilibrium_states, voltage_of_speed
from drill_sim.equilibria.stability import (
    critical_pair_real_part,
    jacobian,
    reduced_indices,
    reduced_names,
    vector_field,
)
from drill_sim.model.inputs import InputError
from drill_sim.model.models import make_model
from drill_sim.model.parameters import RigParameters
from drill_sim.rig.plant import RigPlant

#: classes of the two-parameter map
MAP_CLASSES = ("stable", "both", "stick_slip", "unstable")


@dataclass(frozen=True)
class LoopEquilibrium:
    """One equilibrium of the closed loop.

    setpoint (rad/s), omega (rad/s, both discs), voltage (V, what holds it),
    within_limit (|voltage| <= voltage_limit), state (the plant's full state),
    controller_state (the law's states, :attr:`LinearLaw.state_names` order),
    eigenvalues of the augmented Jacobian, stable (all real parts < 0).
    """

    setpoint: float
    omega: float
    voltage: float
    within_limit: bool
    state: np.ndarray
    controller_state: np.ndarray
    eigenvalues: np.ndarray

    @property
    def stable(self) -> bool:
        return bool(np.all(self.eigenvalues.real < 0))

    def to_dict(self) -> dict:
        return {"setpoint": self.setpoint, "omega": self.omega, "voltage": self.voltage,
                "within_limit": self.within_limit, "stable": self.stable,
                "eigenvalues": [[float(e.real), float(e.imag)] for e in self.eigenvalues]}


def _selector(model) -> np.ndarray:
    names = reduced_names(model)
    S = np.zeros((len(LINEAR_INPUTS), len(names)))
    for i, name in enumerate(LINEAR_INPUTS):
        S[i, names.index(name)] = 1.0
    return S


def _input_column(model, Y: np.ndarray, u: float, sign: int) -> np.ndarray:
    """d f / d u of the reduced slip field at the state Y (central difference)."""
    h = 1e-6
    diff = vector_field(model, Y, u + h, sign) - vector_field(model, Y, u - h, sign)
    return diff[0, reduced_indices(model)] / (2 * h)


def loop_jacobian(params: RigParameters, law: ControlLaw, Y: np.ndarray, u: float
                  ) -> np.ndarray:
    """The augmented Jacobian (module docstring) at the plant state Y and voltage u."""
    model = make_model(params)
    lin = law.linear()
    Y = np.atleast_2d(Y)
    sign = 1 if Y[0, model.state_names.index("omega_l")] >= 0 else -1
    Jp = jacobian(model, Y, u, sign)[0]
    b = _input_column(model, Y, u, sign)
    S = _selector(model)
    top = np.hstack([Jp + np.outer(b, lin.D @ S), np.outer(b, lin.C)])
    bottom = np.hstack([lin.B @ S, lin.A])
    return np.vstack([top, bottom])


def loop_equilibrium(params: RigParameters, law: ControlLaw) -> LoopEquilibrium:
    """The closed loop's rotating equilibrium at the law's current tunables (the speed
    from the law's equations, for an integrating law its set-point); InputError if the
    equations have no solution near the set-point."""
    lin = law.linear()
    r = float(law.values().get("setpoint", 0.0))
    model = make_model(params)
    S = _selector(model)
    idx = reduced_indices(model)
    n = len(lin.state_names)

    def plant(w):
        Y = equilibrium_states(params, w)
        return Y, (Y[0, idx] @ S.T), float(voltage_of_speed(params, w))

    def residual(z):
        xc, w = z[:n], z[n]
        _, y, u = plant(w)
        return np.concatenate([lin.A @ xc + lin.B @ y + lin.E * r,
                               [lin.C @ xc + lin.D @ y + lin.F * r - u]])

    # a first guess: omega = r, controller states by least squares
    _, y0, u0 = plant(r if r != 0 else 1e-3)
    M = np.vstack([lin.A, lin.C])
    rhs = np.concatenate([-(lin.B @ y0 + lin.E * r), [u0 - lin.D @ y0 - lin.F * r]])
    xc0 = np.linalg.lstsq(M, rhs, rcond=None)[0]
    z, info, ok, msg = fsolve(residual, np.concatenate([xc0, [r]]), full_output=True,
                              xtol=1e-12)
    if ok != 1 or np.max(np.abs(residual(z))) > 1e-8:
        raise InputError(f"{law.name}: no closed-loop equilibrium near set-point {r:g} rad/s "
                         f"({msg.strip()})")
    xc, w = z[:n], float(z[n])
    Y, _, u = plant(w)
    ev = np.linalg.eigvals(loop_jacobian(params, law, Y, u))
    return LoopEquilibrium(setpoint=r, omega=w, voltage=u,
                           within_limit=bool(abs(u) <= params.voltage_limit),
                           state=Y[0], controller_state=xc, eigenvalues=ev)


@dataclass(frozen=True)
class LoopHopf:
    """A Hopf point of the closed loop along ``parameter``: its value, the speed and
    voltage there, and the frequency of the critical pair (rad/s)."""

    parameter: str
    value: float
    omega: float
    voltage: float
    frequency: float

    def to_dict(self) -> dict:
        return {"parameter": self.parameter, "value": self.value, "omega": self.omega,
                "voltage": self.voltage, "frequency": self.frequency}


@dataclass
class LoopScan:
    """The closed loop's equilibria along one tunable ``parameter`` of the law.

    values, omega (rad/s), voltage (V), within_limit, stable, critical (real part of the
    critical pair, 1/s; nan where all eigenvalues are real), max_real (largest real
    part), hopf (:class:`LoopHopf`), runs (the simulated runs from rest at some values:
    ``(value, Assessment)``, empty unless simulated).
    """

    law: str
    parameter: str
    values: np.ndarray
    omega: np.ndarray
    voltage: np.ndarray
    within_limit: np.ndarray
    stable: np.ndarray
    critical: np.ndarray
    max_real: np.ndarray
    hopf: list[LoopHopf] = field(default_factory=list)
    runs: list[tuple[float, Assessment]] = field(default_factory=list)

    def to_dict(self) -> dict:
        def arr(a):
            return [None if not np.isfinite(x) else float(x) for x in np.asarray(a, float)]
        return {"law": self.law, "parameter": self.parameter, "values": arr(self.values),
                "omega": arr(self.omega), "voltage": arr(self.voltage),
                "within_limit": [bool(x) for x in self.within_limit],
                "stable": [bool(x) for x in self.stable], "critical": arr(self.critical),
                "max_real": arr(self.max_real), "hopf": [h.to_dict() for h in self.hopf],
                "runs": [dict(value=v, **assessment_dict(a)) for v, a in self.runs]}


def assessment_dict(a: Assessment) -> dict:
    """The numbers of an :class:`Assessment`, JSON-ready."""
    return {"suppressed": a.suppressed, "class": a.steady.cls, "stick_count": a.stick_count,
            "stuck_fraction": a.stuck_fraction, "omega_min": a.omega_min,
            "omega_max": a.omega_max, "omega_mean": a.omega_mean,
            "period": a.steady.period, "t0": a.t0, "t1": a.t1}


def _with(law: ControlLaw, name: str, value: float) -> ControlLaw:
    law.set(**{name: value})
    return law


def scan(params: RigParameters, law: ControlLaw, parameter: str, values) -> LoopScan:
    """Equilibria and stability of the loop at each value of the law's tunable
    ``parameter`` (the others as ``law`` has them), Hopf points bisected between grid
    values (the law is left at its original tunables)."""
    values = np.asarray(values, float)
    keep = law.values()
    if parameter not in keep:
        raise InputError(f"{law.name}: unknown tunable {parameter!r} (known: "
                         f"{', '.join(keep)})")
    try:
        eqs = [loop_equilibrium(params, _with(law, parameter, v)) for v in values]

        def crit(v):
            e = loop_equilibrium(params, _with(law, parameter, v)).eigenvalues
            return float(critical_pair_real_part(e)[0])

        out = LoopScan(law.name, parameter, values,
                       omega=np.array([e.omega for e in eqs]),
                       voltage=np.array([e.voltage for e in eqs]),
                       within_limit=np.array([e.within_limit for e in eqs]),
                       stable=np.array([e.stable for e in eqs]),
                       critical=np.array([critical_pair_real_part(e.eigenvalues)[0]
                                          for e in eqs]),
                       max_real=np.array([e.eigenvalues.real.max() for e in eqs]))
        c = out.critical
        for i in range(values.size - 1):
            if np.isfinite(c[i]) and np.isfinite(c[i + 1]) and c[i] * c[i + 1] < 0:
                v = brentq(crit, values[i], values[i + 1], xtol=1e-10)
                e = loop_equilibrium(params, _with(law, parameter, v))
                pair = e.eigenvalues[np.argmin(np.abs(e.eigenvalues.real)
                                               + 1e9 * (np.abs(e.eigenvalues.imag) < 1e-9))]
                out.hopf.append(LoopHopf(parameter, float(v), e.omega, e.voltage,
                                         float(abs(pair.imag))))
    finally:
        law.set(**keep)
    return out


def simulate_from_rest(params: RigParameters, law: ControlLaw, duration: float, *,
                       rate: float = 1000.0, window: float = ASSESS_WINDOW,
                       band: float = ASSESS_BAND) -> Assessment:
    """The sampled loop from rest (0 V until the first answer) for ``duration`` s on
    :class:`RigPlant`, assessed over the last ``window`` s."""
    law.reset()
    run = run_closed_loop(RigPlant(params, rate=rate), law, duration, true_state=True)
    return run.assess(window=window, band=band)


def simulate_scan(params: RigParameters, law: ControlLaw, parameter: str, values,
                  duration: float, progress: Callable[[str], None] | None = None,
                  **kw) -> list[tuple[float, Assessment]]:
    """:func:`simulate_from_rest` at each value of ``parameter``."""
    keep = law.values()
    out = []
    try:
        for v in np.asarray(values, float):
            a = simulate_from_rest(params, _with(law, parameter, float(v)), duration, **kw)
            out.append((float(v), a))
            if progress:
                progress(f"{parameter} = {v:g}: {a.summary()}")
    finally:
        law.set(**keep)
    return out


@dataclass
class LoopMap:
    """The loop over two tunables: ``x`` (columns) and ``y`` (rows) grids, the
    equilibrium's stability ``stable[i, j]`` at (x[j], y[i]), the voltage it needs,
    and, where simulated, the class of the run from rest (:data:`MAP_CLASSES`; "" where
    not simulated) and its assessment numbers."""

    law: str
    x_name: str
    x: np.ndarray
    y_name: str
    y: np.ndarray
    stable: np.ndarray
    voltage: np.ndarray
    classes: np.ndarray
    runs: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"law": self.law, "x_name": self.x_name, "x": self.x.tolist(),
                "y_name": self.y_name, "y": self.y.tolist(),
                "stable": self.stable.astype(int).tolist(), "voltage": self.voltage.tolist(),
                "classes": self.classes.tolist(),
                "runs": [{self.x_name: x, self.y_name: y, **assessment_dict(a)}
                         for (x, y), a in self.runs.items()]}


def map_class(stable: bool, a: Assessment) -> str:
    """The map's class from the equilibrium's stability and the run from rest."""
    sticks = a.stick_count > 0
    if stable:
        return "both" if sticks else "stable"
    return "stick_slip" if sticks else "unstable"


def loop_map(params: RigParameters, law: ControlLaw, x_name: str, x_values, y_name: str,
             y_values, duration: float | None = None,
             progress: Callable[[str], None] | None = None, **kw) -> LoopMap:
    """The two-parameter map (module docstring); runs from rest only if ``duration``."""
    x, y = np.asarray(x_values, float), np.asarray(y_values, float)
    keep = law.values()
    for name in (x_name, y_name):
        if name not in keep:
            raise InputError(f"{law.name}: unknown tunable {name!r} (known: "
                             f"{', '.join(keep)})")
    stable = np.zeros((y.size, x.size), bool)
    volt = np.zeros((y.size, x.size))
    classes = np.full((y.size, x.size), "", dtype=object)
    out = LoopMap(law.name, x_name, x, y_name, y, stable, volt, classes)
    try:
        for i, yv in enumerate(y):
            for j, xv in enumerate(x):
                law.set(**{x_name: float(xv), y_name: float(yv)})
                e = loop_equilibrium(params, law)
                stable[i, j], volt[i, j] = e.stable, e.voltage
                if duration:
                    a = simulate_from_rest(params, law, duration, **kw)
                    out.runs[(float(xv), float(yv))] = a
                    classes[i, j] = map_class(e.stable, a)
                    if progress:
                        progress(f"{x_name} = {xv:g}, {y_name} = {yv:g}: {classes[i, j]} "
                                 f"({a.summary()})")
    finally:
        law.set(**keep)
    out.classes = classes.astype(str)
    return out


__all__ = ["LoopEquilibrium", "LoopHopf", "LoopMap", "LoopScan", "MAP_CLASSES",
           "assessment_dict", "loop_equilibrium", "loop_jacobian", "loop_map", "map_class",
           "scan", "simulate_from_rest", "simulate_scan"]
