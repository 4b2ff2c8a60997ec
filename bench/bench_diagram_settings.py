"""The bifurcation diagram under other shooting settings: its time and located points.

    .venv/bin/python bench/bench_diagram_settings.py [--config full] [--range 0 12]
        [--workers 2] [--repeat 1] [--above 8.7] [--profile ROWS] [SETTING=VALUE ...]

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


def _compiled_time(run) -> None:
    """One run with the kernel's entry points timed (wall s inside each, per cent of the
    run): what is left is Python."""
    from drill_sim.simulate import backend

    kern = backend.kernel()
    if kern is None:
        print(f"  no kernel: {backend.reason()}")
        return
    names = ("run_events", "run_phase", "stick_phase_event", "variational_steps",
             "dense_states")
    spent = {name: [0, 0.0] for name in names}
    originals = {name: getattr(kern, name) for name in names}

    def timed(name, fn):
        def call(*args):
            t0 = time.perf_counter()
            try:
                return fn(*args)
            finally:
                spent[name][0] += 1
                spent[name][1] += time.perf_counter() - t0
        return call

    for name, fn in originals.items():
        setattr(kern, name, timed(name, fn))
    try:
        t0 = time.perf_counter()
        run()
        total = time.perf_counter() - t0
    finally:
        for name, fn in originals.items():
            setattr(kern, name, fn)
    inside = sum(v[1] for v in spent.values())
    print(f"  a run with the kernel's entry points timed: {total:.2f} s, {inside:.2f} s "
          f"({100 * inside / total:.0f} %) in compiled code:")
    for name, (calls, seconds) in spent.items():
        print(f"    {name:18s} {calls:6d} calls {seconds:7.3f} s {100 * seconds / total:5.1f} %")


def _profile(run, rows: int) -> None:
    """cProfile of one run: the top ``rows`` functions by cumulative and by own time, in
    per cent of the profiled total (cProfile slows call-heavy Python: compare rows; it
    also credits part of a compiled call's time to the built-in call after it, so the
    compiled share is measured apart first)."""
    import cProfile
    import io
    import pstats

    _compiled_time(run)
    prof = cProfile.Profile()
    prof.runcall(run)
    total = pstats.Stats(prof).total_tt
    print(f"  profiled run: {total:.2f} s under cProfile")
    for key, title in (("cumulative", "cumulative"), ("tottime", "own")):
        out = io.StringIO()
        st = pstats.Stats(prof, stream=out)
        st.sort_stats(key)
        print(f"  top {rows} by {title} time (% of the profiled total):")
        for func in st.fcn_list[:rows]:
            cc, nc, tt, ct, _ = st.stats[func]
            value = ct if key == "cumulative" else tt
            name = f"{Path(func[0]).name}:{func[1]}({func[2]})"
            print(f"    {100 * value / total:5.1f} %  {nc:7d} calls  {name}")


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
    p.add_argument("--profile", type=int, default=0, metavar="ROWS",
                   help="one more run under cProfile (after the timed ones): its top ROWS "
                        "functions by cumulative and by own time")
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
    if a.profile:
        _profile(lambda: compute_diagram(params, "u", tuple(a.range), settings=settings,
                                         workers=a.workers), a.profile)
    for b in sorted(d.bifurcations, key=lambda b: b.p):
        if b.p > a.above:
            branch = d.branches[b.branch] if b.branch is not None else None
            print(f"  {b.label:5s} {b.type:20s} {b.p:.7f} V   branch "
                  f"{getattr(branch, 'label', '-')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
