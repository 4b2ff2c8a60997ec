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

from drill_sim.model.models import make_model
from drill_sim.model.parameters import load_parameters
from drill_sim.simulate import backend
from drill_sim.simulate.simulator import simulate


def warm() -> float:
    """Compile (or load) every signature the simulator uses and mark the cache warm;
    returns the seconds it took."""
    t0 = time.perf_counter()
    os.environ[backend.MODE_VARIABLE] = "on"
    backend._state.clear()
    for config in ("torsional", "full"):
        model = make_model(load_parameters(config))
        for method in ("RK45", "DOP853"):
            result = simulate(model, 6.0, 3.0, method=method)
            if result.simulator.backend != "kernel":
                raise RuntimeError(f"kernel not used: {result.simulator.backend}")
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
