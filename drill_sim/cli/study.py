"""``drill-sim study SPEC.yaml --output DIR``: a parameter study (docs/studies.md), and
``drill-sim study-plot DIR``: its plots."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from drill_sim.cli.common import CliError, parse_whole


def add_parser(sub) -> None:
    st = sub.add_parser("study", help="parameter study: bifurcation points, steady states or "
                                      "equilibrium quantities over a grid or random samples "
                                      "(Dask; Parquet table)")
    st.add_argument("spec", help="study spec YAML (config/studies/*.yaml, docs/studies.md)")
    st.add_argument("--output", required=True, help="output folder (results.parquet, ...)")
    st.add_argument("--resume", action="store_true",
                    help="continue a study in --output: compute only the missing points")
    st.add_argument("--workers", default=None,
                    help="worker processes of the embedded Dask LocalCluster (default: one "
                         "per core); 0: compute in this process, no Dask")
    st.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                    help="send the points to this running Dask scheduler instead")
    st.add_argument("--plot", action="store_true", help="write the plots at the end "
                                                        "(as drill-sim study-plot)")
    st.add_argument("--quiet", action="store_true", help="no progress bar")
    st.set_defaults(run=run)
    sp = sub.add_parser("study-plot", help="plots of a study: bifurcation points against "
                                           "the varied parameter, region map, histograms")
    sp.add_argument("folder", help="the --output folder of drill-sim study")
    sp.add_argument("--output", default=None, help="PNG to write (default: DIR/study.png)")
    sp.add_argument("--table", action="store_true",
                    help="also print the table (all columns but the JSON ones)")
    sp.set_defaults(run=run_plot)


def _duration(s: float | None) -> str:
    if s is None:
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else \
        f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s"


class ProgressBar:
    """points done / total, failed, elapsed and ETA on stderr: one line redrawn on a
    terminal, a line every 10 s (and at the end) otherwise."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.last = 0.0

    def __call__(self, p) -> None:
        width = 30
        fill = int(width * p.done / p.total) if p.total else width
        text = (f"[{'#' * fill}{'.' * (width - fill)}] {p.done}/{p.total} points, "
                f"{p.failed} failed, {_duration(p.elapsed)} elapsed, "
                f"ETA {_duration(p.eta) if p.computed < p.todo else '0s'}")
        now = time.monotonic()
        if self.tty:
            print("\r" + text, end="", file=self.stream, flush=True)
        elif now - self.last >= 10 or p.computed == p.todo:
            print(text, file=self.stream, flush=True)
            self.last = now

    def close(self) -> None:
        if self.tty:
            print(file=self.stream)


def run(args: argparse.Namespace) -> int:
    from drill_sim.study.runner import run_study
    from drill_sim.study.spec import load_spec

    workers = None if args.workers is None else parse_whole(args.workers, "--workers")
    if args.scheduler and workers is not None:
        raise CliError("--workers and --scheduler: the scheduler's cluster has its workers")
    if args.scheduler and not args.scheduler.startswith(("tcp://", "tls://", "inproc://")):
        raise CliError(f"--scheduler {args.scheduler!r}: expected tcp://HOST:PORT")
    spec = load_spec(args.spec)
    bar = None if args.quiet else ProgressBar()
    try:
        res = run_study(spec, args.output, resume=args.resume, workers=workers,
                        scheduler=args.scheduler, progress=bar)
    except KeyboardInterrupt:
        if bar:
            bar.close()
        from drill_sim.study import store

        n = len(store.done_ids(Path(args.output)))
        print(f"drill-sim: interrupted: {n} points saved in {args.output}; "
              "--resume computes the rest", file=sys.stderr)
        return 130
    if bar:
        bar.close()
    print(f"{spec.name}: {res.total} points, {res.computed} computed now, {res.failed} "
          f"failed, {res.seconds:.1f} s; wrote {res.table}")
    if args.plot:
        from drill_sim.study.plot import plot_study

        for path in plot_study(args.output):
            print(f"wrote {path}")
    return 0


def _cell(v) -> str:
    if v is None:
        return "-"
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def _print_table(table) -> None:
    names = [n for n in table.column_names if n != "bifurcations"]
    rows = [[_cell(v) for v in r.values()] for r in table.select(names).to_pylist()]
    width = [max(len(n), *(len(r[i]) for r in rows)) for i, n in enumerate(names)]
    print(" ".join(n.rjust(w) for n, w in zip(names, width, strict=True)))
    for r in rows:
        print(" ".join(c.rjust(w) for c, w in zip(r, width, strict=True)))


def run_plot(args: argparse.Namespace) -> int:
    from drill_sim.study import store
    from drill_sim.study.plot import intervals, plot_study

    for path in plot_study(args.folder, args.output):
        print(f"wrote {path}")
    if args.table:
        _print_table(store.load(Path(args.folder)))
    if store.about(args.folder).get("mode") == "samples":
        print(f"{'column':>14} {'n':>4} {'mean':>12} {'std':>10} {'2.5 %':>12} {'97.5 %':>12}")
        for name, n, mean, std, lo, hi in intervals(args.folder):
            print(f"{name:>14} {n:4d} {mean:12.6g} {std:10.3g} {lo:12.6g} {hi:12.6g}")
    return 0
