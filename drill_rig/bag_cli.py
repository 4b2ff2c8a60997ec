"""``drill-rig bag recover BAG [--output DIR]``: a clean, indexed copy of a damaged bag.

A recorder killed with SIGKILL leaves its last split without index and metadata; a
damaged disk leaves unreadable regions. ``recover`` reads whatever is readable
(:mod:`drill_sim.io.recover`), writes it into a new bag folder (default ``BAG-recovered``)
with ``metadata.yaml`` and an indexed MCAP, and prints what it read and what it skipped.
The original is left as it is. ``drill-rig analyze`` and ``play`` read damaged bags the
same way on the fly, with a warning.
"""

from __future__ import annotations

import argparse
import sys

from drill_rig.cli import CommandParser
from drill_rig.runner import error_exit


def parser() -> argparse.ArgumentParser:
    p = CommandParser(prog="drill-rig bag", description="Bag tools.")
    sub = p.add_subparsers(dest="tool", required=True)
    rec = sub.add_parser("recover", help="rebuild a damaged or unclosed bag as a new, "
                         "indexed bag with metadata.yaml")
    rec.add_argument("bag", help="the bag folder")
    rec.add_argument("--output", help="new bag folder (default BAG-recovered)")
    return p


def main(argv=None) -> int:
    args = parser().parse_args(sys.argv[1:] if argv is None else argv)
    from drill_sim.io.bags import BagError
    from drill_sim.io.recover import recover_bag

    try:
        r = recover_bag(args.bag, args.output)
    except BagError as exc:
        return error_exit(f"bag recover: {exc}")
    print(f"drill-rig bag recover: {r.n_messages} messages on {len(r.counts)} topics "
          f"-> {r.output}")
    for note in r.notes:
        print(f"  skipped/recovered: {note}")
    if not r.notes:
        print("  the bag was clean: nothing skipped")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
