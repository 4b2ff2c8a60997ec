"""Soak: plant, filter and recorder over a long simulated run; memory of each process.

    .venv/bin/python bench/soak.py                      # one hour of simulated time
    .venv/bin/python bench/soak.py --sim-seconds 120    # a short version

Starts ``drill-rig up --config torsional --sim-time --bag DIR`` (plant at ``--rate``
1 kHz, the filter, the recorder; simulated time as fast as the subscribers keep up),
samples the resident set size (VmRSS, /proc/PID/status) of each child every
``--sample-s`` wall seconds together with the plant's simulated time (its /clock),
stops after ``--sim-seconds`` of simulated time (or ``--max-wall-s``), then reports per
process the RSS at start and end and the slope of a least-squares line through the
samples, in MB per hour of simulated time, and checks the bag: joint_states messages
against the plant's ticks (every sample in the bag?). The recorder's slope includes
the bag's growing index (a few dozen bytes per chunk of up to 1 s), so a flat line
means no growth beyond it. Exits 0 always (a benchmark, not a test).
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def rss_mb(pid: int) -> float | None:
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    m = re.search(r"VmRSS:\s+(\d+) kB", text)
    return int(m.group(1)) / 1024.0 if m else None


class ClockWatch:
    """The newest /clock of the domain (its own rclpy context)."""

    def __init__(self, domain: int):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("soak_clock", context=self.context)
        self.t = 0.0
        self.node.create_subscription(Clock, "/clock", self._on, 10)
        self.ex = SingleThreadedExecutor(context=self.context)
        self.ex.add_node(self.node)

    def _on(self, msg) -> None:
        self.t = msg.clock.sec + 1e-9 * msg.clock.nanosec

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=min(0.1, max(end - time.monotonic(), 0.0)))

    def close(self) -> None:
        self.node.destroy_node()
        self.context.try_shutdown()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sim-seconds", type=float, default=3600.0)
    p.add_argument("--rate", type=float, default=1000.0)
    p.add_argument("--sample-s", type=float, default=5.0, help="wall s between RSS samples")
    p.add_argument("--max-wall-s", type=float, default=4 * 3600.0)
    p.add_argument("--keep", action="store_true", help="keep the bag")
    args = p.parse_args()

    from drill_rig.processes import node_env

    domain = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    work = Path(tempfile.mkdtemp(prefix="soak-"))
    bag = work / "bag"
    log = work / "up.log"
    env = node_env(domain_id=domain)
    env.pop("DRILL_RIG_PARENT_PID", None)
    up = subprocess.Popen([sys.executable, "-m", "drill_rig.cli", "up", "--config", "torsional",
                           "--sim-time", "--rate", repr(args.rate), "--bag", str(bag)],
                          env=env, stdout=log.open("w"), stderr=subprocess.STDOUT,
                          start_new_session=True, cwd=ROOT)
    watch = ClockWatch(domain)
    kids: dict[str, int] = {}
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(kids) < 3 and up.poll() is None:
        kids = {k: int(v) for k, v in re.findall(r"(\w+) \(pid (\d+)\)", log.read_text())}
        time.sleep(0.5)
    if len(kids) < 3:
        print(f"soak: the bring-up did not start:\n{log.read_text()[-2000:]}")
        up.kill()
        return 0
    print(f"soak: {', '.join(f'{k} {v}' for k, v in kids.items())}; bag {bag}; load "
          f"{os.getloadavg()[0]:.1f}", flush=True)
    samples = []          # (wall, sim, {name: rss})
    t0 = time.monotonic()
    while up.poll() is None and time.monotonic() - t0 < args.max_wall_s:
        watch.spin(args.sample_s)
        row = {k: rss_mb(pid) for k, pid in kids.items()}
        samples.append((time.monotonic() - t0, watch.t, row))
        print(f"  wall {samples[-1][0]:7.0f} s  sim {watch.t:8.1f} s  " + "  ".join(
            f"{k} {v:6.1f} MB" for k, v in row.items() if v is not None), flush=True)
        if watch.t >= args.sim_seconds:
            break
    t_sim = watch.t
    up.send_signal(signal.SIGINT)
    try:
        up.wait(120)
    except subprocess.TimeoutExpired:
        up.kill()
    watch.close()
    wall = time.monotonic() - t0
    print(f"\nsoak: {t_sim:.0f} s simulated in {wall:.0f} s wall ({t_sim / wall:.2f}x), "
          f"rate {args.rate:g} Hz, load {os.getloadavg()[0]:.1f}")
    print(f"{'process':10s} {'RSS start':>10s} {'RSS end':>10s} {'slope MB/sim-h':>15s}")
    for name in kids:
        pts = [(sim, row[name]) for _, sim, row in samples if row.get(name) is not None]
        if len(pts) < 3:
            continue
        sim, rss = np.array(pts).T
        half = sim > sim.max() / 4          # past start-up: imports, first allocations
        slope = np.polyfit(sim[half], rss[half], 1)[0] * 3600 if half.sum() >= 3 else np.nan
        print(f"{name:10s} {rss[0]:8.1f} MB {rss[-1]:8.1f} MB {slope:15.2f}")
    try:
        import warnings

        from drill_sim.io.bags import open_bag

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            b = open_bag(bag)
        n = b.counts.get("/joint_states", 0)
        print(f"bag: {n} joint_states for about {t_sim * args.rate:.0f} plant ticks "
              f"({n / max(t_sim * args.rate, 1):.4f}); notes: {b.notes or 'none'}")
    except Exception as exc:  # noqa: BLE001 - report, do not fail
        print(f"bag: unreadable: {exc}")
    if not args.keep:
        import shutil

        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
