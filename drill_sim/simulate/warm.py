"""Compile the simulation kernel into its cache (drill_sim.simulate.backend) and mark it warm.

    python -m drill_sim.simulate.warm

``scripts/setup`` runs it once after an install; a process that finds the cache cold
(``DRILL_SIM_KERNEL=auto``) starts it in the background and simulates on the Python
loop meanwhile. Apart from the backend because it runs the simulator, which asks the
backend for the kernel.
"""

from __future__ import annotations

import os
import time

import numpy as np

from drill_sim.model.inputs import Voltage
from drill_sim.model.models import make_model
from drill_sim.model.parameters import load_parameters
from drill_sim.simulate import backend
from drill_sim.simulate.simulator import Simulator, simulate


def _run_each_signature() -> list[str]:
    """A short run of each model on each integrator (kernel.run_events), the same
    streaming (kernel.run_phase: phase by phase), and a call of the variational step
    kernel on its steps; the backends they used."""
    used = []
    for config in ("torsional", "full"):
        model = make_model(load_parameters(config))
        for method in ("RK45", "DOP853"):
            sim = simulate(model, 6.0, 3.0, method=method).simulator
            used.append(sim.backend)
            sim.sample(np.linspace(0.0, 6.0, 3))          # kernel.dense_states
            _variational_signature(sim)
            streaming = Simulator(model, keep_dense=False, method=method)
            streaming.advance(6.0, Voltage.make(3.0, model.params.voltage_limit))
            used.append(streaming.backend)
    return used


def _variational_signature(sim) -> None:
    """Load (or compile) kernel.variational_steps with the argument types of
    drill_sim.periodic.variational, on an empty span of the run's steps."""
    field = sim.compiled_field()
    if field is None:
        return
    kern, mid, P, lid, L = field
    t0, h, y0, Q, _ = sim.steps.arrays()
    c, b = np.zeros(1), np.zeros(1)
    # the span ends where it starts, so no step is taken: only the argument types matter
    # (u, the Jacobian step and the tableau are placeholders of their types)
    u, jac_step = 3.0, 1.0
    kern.variational_steps(mid, P, lid, L, 1, 1, True, u, t0, h, y0, Q, float(t0[0]),
                           sim.model.state_scale(), True, jac_step, c, np.zeros((1, 1)), b,
                           np.eye(sim.n + 1))


def preload() -> float:
    """Load the compiled signatures into this process if the backend uses the kernel
    (nothing is forced: ``DRILL_SIM_KERNEL`` and a cold cache decide as always); returns
    the seconds it took. A study worker runs it before its first point, so that no
    point's time carries the load (about a second)."""
    t0 = time.perf_counter()
    if backend.kernel() is not None:
        _run_each_signature()
    return time.perf_counter() - t0


def warm() -> float:
    """Compile (or load) every signature the simulator uses and mark the cache warm;
    returns the seconds it took."""
    t0 = time.perf_counter()
    os.environ[backend.MODE_VARIABLE] = "on"
    backend._state.clear()
    for used in _run_each_signature():
        if used != "kernel":
            raise RuntimeError(f"kernel not used: {used}")
    path = backend.cache_dir()
    (path / backend._WARM_MARKER).write_text(f"{time.time()}\n")
    try:
        (path / backend._WARMING).unlink()
    except OSError:
        pass
    return time.perf_counter() - t0


if __name__ == "__main__":
    seconds = warm()
    print(f"drill-sim kernel compiled and cached in {backend.cache_dir()} ({seconds:.1f} s)")
