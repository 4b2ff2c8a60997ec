"""Memory of the bag writer alone: where the recorder's slow RSS growth in the soak comes
from (bench/soak.py).

    .venv/bin/python bench/bench_bag_memory.py [--sim-seconds 1800] [--warm-up 300]

Writes ``--sim-seconds`` of a 1 kHz rig's messages (joint_states, joint_states_filtered
and brake_force each tick, in batches of 10 ticks as the recorder writes them) through
:class:`drill_sim.io.bags.BagWriter` with 60 s splits, in this process, no ROS. From the
end of ``--warm-up`` on it reports the growth of the resident set size and of the live
Python objects (tracemalloc), with the biggest growing allocation sites: what the writer
keeps (an index, per-split records) against what the allocator does not give back.
Exits 0 always (a report).
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
import tempfile
import tracemalloc
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from drill_sim.io.bags import BagWriter  # noqa: E402

TICK_NS = 1_000_000
PAYLOADS = {"/joint_states": b"\x00\x01\x00\x00" + b"x" * 180,
            "/joint_states_filtered": b"\x00\x01\x00\x00" + b"y" * 180,
            "/brake_force": b"\x00\x01\x00\x00" + b"z" * 20}


def rss_mb() -> float:
    text = Path("/proc/self/status").read_text()
    return int(re.search(r"VmRSS:\s+(\d+) kB", text).group(1)) / 1024.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-seconds", type=int, default=1800)
    ap.add_argument("--warm-up", type=int, default=300)
    args = ap.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="bench_bag_memory_"))
    writer = BagWriter(folder / "bag", split_duration=60.0)
    for topic in (*PAYLOADS, "/applied_voltage"):
        writer.add_topic(topic)
    writer.open()
    tracemalloc.start(8)
    ns, first, rss0 = 0, None, None
    try:
        for second in range(1, args.sim_seconds + 1):
            for _ in range(100):
                batch = []
                for _ in range(10):
                    ns += TICK_NS
                    batch.extend((topic, ns, data) for topic, data in PAYLOADS.items())
                writer.write_batch(batch)
            if second == args.warm_up:
                first, rss0 = tracemalloc.take_snapshot(), rss_mb()
            if second % 300 == 0:
                print(f"  {second:6d} s simulated  RSS {rss_mb():7.1f} MB", flush=True)
        last = tracemalloc.take_snapshot()
        hours = (args.sim_seconds - args.warm_up) / 3600.0
        diff = last.compare_to(first, "lineno")
        objects = sum(d.size_diff for d in diff) / 2**20
        grown = rss_mb() - rss0
        print(f"from {args.warm_up} s to {args.sim_seconds} s simulated: RSS +{grown:.2f} MB "
              f"({grown / hours:.2f} MB per simulated hour), live Python objects "
              f"+{objects:.2f} MB ({objects / hours:.2f} MB per hour)")
        print("largest growing allocation sites:")
        for d in diff[:4]:
            print(f"  {d}")
    finally:
        writer.close()
        shutil.rmtree(folder, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
