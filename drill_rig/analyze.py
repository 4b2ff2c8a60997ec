"""``drill-rig analyze BAG``: the experiment's classification and figures from a bag.

    drill-rig analyze BAG [--output-dir DIR] [--namespace NS] [--min-step S] [--record S]

Reads the record (:func:`drill_sim.io.bags.read_record`; no ROS needed), cuts it into
constant-voltage steps (the experiment's step events if the bag has them, else every
change of the applied voltage), classifies each step's last window and writes into DIR
(default ``BAG_analysis`` next to the bag):

* ``steps.csv`` -- one row per step, the columns of drill_sim.experiment.sweep (class, means of
  maxima/minima, period, r, window);
* ``bifurcation.png`` -- the experimental bifurcation diagram (figure 4.17), and
  ``bifurcation_r.png`` (figure 5.21) when lateral data exist;
* ``psd_omega_l.png`` -- the power spectral density of omega_l per step (figure 4.20);
* ``orbit.png`` -- the lateral orbit in the fixed and co-rotating frames (figures 5.5,
  5.8) when LVDT data exist.

A bag that was not closed (killed recorder) or is truncated is analysed as far as it
could be recovered, and a warning on stderr says what was lost. Bad input (no bag,
missing topics, no step long enough): one line ``drill-rig: error: ...``, exit code 2.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from drill_rig.cli import CommandParser
from drill_sim.io.bags import BagError, BagRecoveryWarning, read_events, read_record


def parser() -> argparse.ArgumentParser:
    p = CommandParser(prog="drill-rig analyze",
                description="Classification (stuck / equilibrium / limit cycle) and the "
                "figures 4.17, 4.20, 5.5/5.8 from a recorded bag.")
    p.add_argument("bag", help="bag folder (as written by drill-rig recorder)")
    p.add_argument("--output-dir", "-o", help="where to write (default: BAG_analysis)")
    p.add_argument("--namespace", default="", help="the rig's namespace in the bag")
    p.add_argument("--min-step", type=float, default=None,
                   help="shortest constant-voltage step, s (default 2)")
    p.add_argument("--record", type=float, default=None,
                   help="classification window per step, s (default 50, 100 below 1 V; "
                   "at most the second half of the step)")
    return p


def _positive(name: str, value):
    if value is not None and not (value == value and 0 < value < float("inf")):
        raise ValueError(f"{name} {value!r}: must be a finite number of seconds > 0")


def analyze(bag, output_dir, namespace: str = "", min_step=None, record=None,
            log=print) -> list:
    """Run the analysis; returns the StepResults (raises BagError / RecordError)."""
    import numpy as np

    from drill_sim.experiment import records as ra
    from drill_sim.experiment.sweep import plot_experiment, write_results_csv

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BagRecoveryWarning)   # reported below instead
        rec = read_record(bag, namespace=namespace)
        events = read_events(bag, namespace=namespace)
    for note in rec.notes:
        print(f"drill-rig: warning: analyze: {bag}: {note}", file=sys.stderr)
    if rec.notes:
        print(f"drill-rig: warning: analyze: {bag} was not closed cleanly; analysing the "
              f"{rec.t.size} samples ({rec.t[0]:.3f} .. {rec.t[-1]:.3f} s) that were "
              f"recovered", file=sys.stderr)
    n_gaps, longest = ra.gaps(rec.t)
    if n_gaps:
        print(f"drill-rig: warning: analyze: {bag}: joint_states has {n_gaps} gap(s), the "
              f"longest {longest:.3f} s: samples were lost before they reached the bag; "
              f"steps across a gap are classified on what is there", file=sys.stderr)
    for name in ("omega_l", "r"):
        values = getattr(rec, name)
        if values is not None and np.isnan(values).any():
            print(f"drill-rig: warning: analyze: {bag}: the filtered {name} is missing at "
                  f"{int(np.isnan(values).sum())} of {values.size} samples; computed from "
                  f"the {'encoder angle' if name == 'omega_l' else 'LVDTs'} there",
                  file=sys.stderr)
    steps = ra.steps_from_events(events, float(rec.t[-1])) if events else []
    source = "experiment events"
    if not steps:
        kw = {} if min_step is None else {"min_step": min_step}
        steps = ra.segment_steps(rec.t, rec.u, record=record, **kw)
        source = "voltage changes"
    omega_l = ra.lower_speed(rec.t, rec.theta_l, rec.omega_l)
    # a torsional plant publishes LVDTs that read exactly 0: no lateral motion to show
    has_lateral = rec.x0 is not None and bool(np.any(rec.x0) or np.any(rec.y0))
    r = ra.lateral_radius(rec.t, rec.x0, rec.y0, rec.r) if has_lateral else None
    rows = ra.classify_steps(rec.t, omega_l, steps, r=r, namespace=namespace)

    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_results_csv(out / "steps.csv", rows)
    name = Path(bag).name
    plot_experiment(rows, out / "bifurcation.png", title=f"{name}: experimental diagram")
    written = ["steps.csv", "bifurcation.png"]
    if r is not None:
        plot_experiment(rows, out / "bifurcation_r.png", title=f"{name}: r", variable="r")
        written.append("bifurcation_r.png")
    ra.plot_psd(rec.t, omega_l, steps, rows, out / "psd_omega_l.png",
                title=f"{name}: PSD of omega_l (fig. 4.20)")
    written.append("psd_omega_l.png")
    if has_lateral:
        ra.plot_orbits(rec.t, rec.x0, rec.y0, rec.theta_u, steps, rows, out / "orbit.png",
                       title=f"{name}: lateral orbit (figs. 5.5, 5.8)")
        written.append("orbit.png")

    speed = "joint_states_filtered" if rec.omega_l is not None else "encoder angles"
    log(f"analyze: {name}: {rec.t.size} samples, {rec.t[0]:.3f} .. {rec.t[-1]:.3f} s; "
        f"{len(steps)} step(s) from {source}; omega_l from {speed}")
    log(f"{'step':>4} {'u (V)':>7} {'dir':>4} {'class':>12} {'mean':>8} {'max':>8} "
        f"{'min':>8} {'period':>7} {'window (s)':>17}")
    for s, row in zip(steps, rows, strict=True):
        log(f"{s.index:>4} {row.voltage:>7.3f} {row.direction:>4} {row.cls:>12} "
            f"{row.omega_l_mean:>8.4f} {row.omega_l_max_mean:>8.4f} "
            f"{row.omega_l_min_mean:>8.4f} {row.period:>7.3f} {s.t0:>8.2f}..{s.t1:<8.2f}")
    log(f"analyze: wrote {', '.join(written)} to {out}")
    return rows


def main(argv=None) -> int:
    from drill_sim.experiment.records import RecordError

    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser().parse_args(argv)
    try:
        _positive("--min-step", args.min_step)
        _positive("--record", args.record)
        bag = Path(args.bag)
        out = Path(args.output_dir) if args.output_dir else bag.parent / f"{bag.name}_analysis"
        analyze(bag, out, namespace=args.namespace, min_step=args.min_step,
                record=args.record)
    except (BagError, RecordError, ValueError, OSError) as err:
        print(f"drill-rig: error: analyze: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
