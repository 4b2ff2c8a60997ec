"""``drill-sim excitation``: an excitation voltage of figure 3.13 as a CSV ``t,u``."""

from __future__ import annotations

import argparse
from pathlib import Path

from drill_sim.cli.common import (
    CSV_BYTES_PER_VALUE,
    MAX_SAMPLES,
    CliError,
    check_folder,
    human_bytes,
    parse_positive,
    parse_whole,
)
from drill_sim.identification.excitation import (
    KINDS,
    PE_ORDER,
    QUASI_RANDOM_GRID_S,
    excitation_order,
    make_excitation,
    write_excitation,
)


def add_parser(sub) -> None:
    exc = sub.add_parser("excitation", help="excitation voltage signal (figure 3.13), CSV t,u")
    exc.add_argument("--kind", choices=KINDS, required=True)
    exc.add_argument("--duration", required=True, help="s")
    exc.add_argument("--seed", default="0", help="random seed (default 0)")
    exc.add_argument("--amplitude", default="5", help="largest |u|, V (default 5, the "
                                                      "amplifier range)")
    exc.add_argument("--output", required=True, help="CSV file to write (columns t,u)")
    exc.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    duration = parse_positive(args.duration, "--duration", "s")
    # at most a row per step of the finer signal's grid, two columns
    n = duration / QUASI_RANDOM_GRID_S
    if not n <= MAX_SAMPLES:
        raise CliError(f"--duration {duration:g} s is {n:.3g} steps of the "
                       f"{QUASI_RANDOM_GRID_S * 1e3:g} ms grid, about "
                       f"{human_bytes(n * 2 * CSV_BYTES_PER_VALUE)} of CSV; refused (at most "
                       f"{MAX_SAMPLES * QUASI_RANDOM_GRID_S:g} s)")
    seed = parse_whole(args.seed, "--seed")
    amplitude = parse_positive(args.amplitude or "5", "--amplitude", "V")
    check_folder(args.output, "--output")
    out = Path(args.output)
    exc = make_excitation(args.kind, duration, seed, amplitude)
    write_excitation(out, exc)
    print(f"wrote {out} ({exc.kind}, {exc.t.size} levels over {duration:g} s, u in "
          f"[{exc.u.min():.3f}, {exc.u.max():.3f}] V, persistently exciting of order "
          f"{excitation_order(exc.t, exc.u)} of {PE_ORDER})")
    return 0
