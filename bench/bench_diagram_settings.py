"""The bifurcation diagram under other shooting settings: its time and located points.

    .venv/bin/python bench/bench_diagram_settings.py [--config full] [--range 0 12]
        [--workers 2] [--repeat 1] [--above 8.7] [SETTING=VALUE ...]

``compute_diagram`` in this process (imports and the kernel's load are not timed, except
in the first of ``--repeat`` runs, which loads the kernel), with the diagram's own
:func:`~drill_sim.bifurcation.diagram.default_periodic_settings` changed by ``SETTING=VALUE``:
any field of :class:`~drill_sim.periodic.branches.PeriodicSettings` (``jacobian=fd``,
``rtol=1e-10``, ``stop_on_repeat=False``, ...) and ``fd_step`` (the relative step of the
finite-difference Jacobians, ``drill_sim.periodic.shooting.FD_STEP``; the diagram's
worker pool forks from this single-threaded process, so the workers see it too).
Prints each run's wall time, then the located points above ``--above`` V with the
branch each lies on.

What it showed for issue 12 (bench/README.md): the full diagram's period doublings that
moved since the finite-difference Jacobians were replaced by the variational ones move
back with ``jacobian=fd``, towards the variational values as ``fd_step`` shrinks, and the
same with either rtol; the ones that disappeared come back with ``stop_on_repeat=False``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _value(name: str, text: str, fields: dict):
    """A PeriodicSettings value of the field's type."""
    kind = type(fields[name])
    if kind is bool:
        if text not in ("True", "False"):
            raise SystemExit(f"{name}={text!r}: True or False")
        return text == "True"
    return kind(text) if kind in (int, float, str) else float(text)


def main(argv=None) -> int:
    from drill_sim.bifurcation.diagram import compute_diagram, default_periodic_settings
    from drill_sim.model.parameters import load_parameters
    from drill_sim.periodic import shooting

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default="full")
    p.add_argument("--range", nargs=2, type=float, default=(0.0, 12.0))
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--repeat", type=int, default=1)
    p.add_argument("--above", type=float, default=-1e9, help="list the points above this u")
    p.add_argument("settings", nargs="*", metavar="SETTING=VALUE")
    a = p.parse_args(argv)
    settings = default_periodic_settings(a.config)
    fields = dataclasses.asdict(settings)
    changes = {}
    for item in a.settings:
        name, _, text = item.partition("=")
        if name == "fd_step":
            shooting.FD_STEP = float(text)
        elif name in fields:
            changes[name] = _value(name, text, fields)
        else:
            raise SystemExit(f"unknown setting {name!r}: fd_step or one of {sorted(fields)}")
    settings = dataclasses.replace(settings, **changes)
    params = load_parameters(a.config)
    print(f"{a.config} {a.range[0]:g}-{a.range[1]:g} V, workers {a.workers}, settings "
          f"{changes or 'the defaults'}, fd_step {shooting.FD_STEP:g}")
    for i in range(a.repeat):
        t0 = time.perf_counter()
        d = compute_diagram(params, "u", tuple(a.range), settings=settings,
                            workers=a.workers)
        print(f"  run {i + 1}: {time.perf_counter() - t0:.2f} s wall")
    for b in sorted(d.bifurcations, key=lambda b: b.p):
        if b.p > a.above:
            branch = d.branches[b.branch] if b.branch is not None else None
            print(f"  {b.label:5s} {b.type:20s} {b.p:.7f} V   branch "
                  f"{getattr(branch, 'label', '-')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
