"""The event-aware flow the shooting methods solve on (thesis section 2.2.2).

:class:`Flow` runs the simulator (:class:`drill_sim.simulate.simulator.Simulator`, exact
stick phases) from a state at a constant voltage without the amplifier's saturation, at the
tight tolerance ``SHOOTING_RTOL``, over a fixed time or to the stick onset of the lower
disc; :func:`free_indices` says which state entries are unknowns. Single shooting
(:mod:`drill_sim.periodic.shooting`), multiple shooting
(:mod:`drill_sim.periodic.multiple_shooting`) and the monodromy
(:mod:`drill_sim.periodic.floquet`) all run this flow, so it lives below them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drill_sim.continuation.engine import EvaluationError
from drill_sim.model.inputs import Voltage
from drill_sim.model.models import RigModel
from drill_sim.simulate.simulator import SimulationError, Simulator

#: tolerance of the shooting runs: finite differences with steps ~1e-6 then carry ~4 digits
SHOOTING_RTOL = 1e-10
#: relative finite-difference step (times the model's state scale)
FD_STEP = 1e-6


class ShootingError(RuntimeError):
    """A periodic orbit could not be computed; the message says at which parameter value,
    in which iteration, with which residual, and what failed."""


def analysis_voltage(u: float) -> Voltage:
    """Constant voltage without the amplifier's saturation: the bifurcation analysis
    studies the model (4.1)/(5.1) itself, e.g. up to 12 V (figure 5.6)."""
    return Voltage("constant", constant=float(u), limit=math.inf)


@dataclass
class Run:
    """One run of the flow from ``y0``: final state, elapsed time (s), events (t, kind)
    relative to the start, and the simulator (dense output when asked for)."""

    y0: np.ndarray
    y: np.ndarray
    T: float
    events: tuple
    simulator: Simulator

    @property
    def signature(self) -> tuple:
        """The event kinds in order: the orbit's mode sequence."""
        return tuple(kind for _, kind in self.events)


class Flow:
    """The event-aware flow of ``model`` at the constant voltage ``u`` (V)."""

    _all_runs = 0        #: runs of every Flow in this process (see :meth:`total_runs`)

    @classmethod
    def total_runs(cls) -> int:
        """Flow runs (run / to_section calls) of all flows in this process so far."""
        return cls._all_runs

    def __init__(self, model: RigModel, u: float, rtol: float = SHOOTING_RTOL,
                 method: str = "DOP853", max_step: float = 1.0):
        self.model = model
        self.u = float(u)
        self.voltage = analysis_voltage(u)
        self.rtol = rtol
        self.method = method
        self.max_step = max_step
        self.n_runs = 0

    def simulator(self, y0, dense: bool = False) -> Simulator:
        return Simulator(self.model, y0=np.asarray(y0, float), rtol=self.rtol,
                         keep_dense=dense, method=self.method, max_step=self.max_step)

    def _finish(self, sim, y0, t0=0.0) -> Run:
        ev = tuple((e.t - t0, e.kind) for e in sim.events
                   if e.kind.startswith(("stick_", "slip_", "reverse_")))
        return Run(np.asarray(y0, float), sim.y.copy(), sim.t - t0, ev, sim)

    def run(self, y0, T: float, dense: bool = False) -> Run:
        """Flow over the fixed time T (s)."""
        self.n_runs += 1
        Flow._all_runs += 1
        sim = self.simulator(y0, dense)
        try:
            sim.advance(float(T), self.voltage)
        except SimulationError as exc:
            raise EvaluationError(f"simulation failed at u = {self.u!r} V: {exc}") from exc
        return self._finish(sim, y0)

    def to_section(self, y0, returns: int = 1, t_max: float = 100.0,
                   dense: bool = False, kind: str = "stick_lower") -> Run:
        """Flow until the ``returns``-th event ``kind`` (default: the lower disc sticks).

        Raises EvaluationError if it does not happen within t_max seconds."""
        self.n_runs += 1
        Flow._all_runs += 1
        sim = self.simulator(y0, dense)
        sim.stop_events = frozenset({kind})
        count = 0
        try:
            while count < returns:
                ev = sim.advance(float(t_max), self.voltage)
                if ev is None:
                    raise EvaluationError(
                        f"the orbit from {np.round(np.asarray(y0), 6).tolist()} does not reach "
                        f"the section ({kind} number {count + 1}) within {t_max:.4g} s at "
                        f"u = {self.u!r} V")
                count += 1
        except SimulationError as exc:
            raise EvaluationError(f"simulation failed at u = {self.u!r} V: {exc}") from exc
        return self._finish(sim, y0)

    def field(self, y) -> np.ndarray:
        """dy/dt at y in the mode the simulator picks there (stick decided from the
        holding torques when a speed is exactly 0)."""
        sim = self.simulator(y)
        sim.advance(sim.t, self.voltage)           # resolves the mode, integrates nothing
        m = sim.mode
        return np.array(self.model.rhs(np.asarray(y, float).tolist(), self.u, m.s_u, m.s_l,
                                       m.fixed))


def free_indices(model: RigModel, stick: bool) -> np.ndarray:
    """State entries that are unknowns: all but theta_u (cyclic), omega_l on the
    stick-onset section (it is 0 there), and the lateral states when they are locked."""
    drop = {model.THETA_U}
    if stick:
        drop.add(model.OMEGA_L)
    if model.has_lateral and model.params.lateral_fixed:
        drop.update(model.LATERAL)
    drop.update(getattr(model, "frozen", ()))   # states a model declares constant
    return np.array([i for i in range(model.n) if i not in drop], int)
