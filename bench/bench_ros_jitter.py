"""Timestamp jitter of the plant in real-time mode at 1 kHz.

    .venv/bin/python bench/bench_ros_jitter.py [--duration 20] [--rate 1000]
                                               [--config torsional]

The plant (real-time mode: a wall-clock timer advances the simulation by the elapsed wall
time) and the filter run as separate processes; this process subscribes to
``joint_states`` (plant) and ``joint_states_filtered`` (filter) with the EventsExecutor and
notes, per message, the header stamp and the wall time of arrival. Printed, per topic:

* stamp intervals (should be exactly 1/rate: every sample is published) p50/p99/max and
  the count of intervals that are not one sample;
* inter-arrival intervals p50/p99/max (wall): how evenly the samples arrive;
* arrival jitter: (arrival - stamp) minus its median, |.| p50/p99/max; i.e. how late a
  sample arrives relative to where the clock says it should, the constant offset between
  the plant's time origin and the wall clock removed;
* the achieved rate (samples per wall second) against the set rate (the baseline).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drill_rig import interface as itf  # noqa: E402


def pct(x, q):
    return float(np.percentile(x, q)) if x.size else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=20.0, help="wall seconds measured")
    ap.add_argument("--rate", type=float, default=1000.0, help="sample rate, Hz")
    ap.add_argument("--config", default="torsional")
    args = ap.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from drill_rig.experiment_cli import make_executor, start_plants

    ns = "/jitter"
    group = start_plants(args.config, [ns], sim_time=False, rate=args.rate)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    data = {itf.JOINT_STATES: ([], []), itf.JOINT_STATES_FILTERED: ([], [])}
    try:
        node = Node("bench_jitter", context=ctx)
        pub = node.create_publisher(Float64, f"{ns}/{itf.MOTOR_VOLTAGE}", itf.command_qos())
        recording = [False]

        def cb(topic):
            stamps, arrivals = data[topic]

            def on(msg):
                if recording[0]:
                    arrivals.append(time.perf_counter())
                    stamps.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
            return on

        for topic in data:
            node.create_subscription(JointState, f"{ns}/{topic}", cb(topic), itf.sensor_qos())
        node.create_timer(0.05, lambda: pub.publish(Float64(data=1.0)))
        ex = make_executor(ctx)
        ex.add_node(node)
        t_end = time.monotonic() + 3.0            # warm-up: discovery, first samples
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        recording[0] = True
        t_end = time.monotonic() + args.duration
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        recording[0] = False
        ex.remove_node(node)
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
        group.stop_all()

    print(f"real-time mode, {args.config}, {args.rate:g} Hz, {args.duration:g} s "
          f"(load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    dt_set = 1.0 / args.rate
    for topic, (stamps, arrivals) in data.items():
        s, a = np.asarray(stamps), np.asarray(arrivals)
        if s.size < 10:
            print(f"  {topic}: only {s.size} messages")
            continue
        ds = np.diff(s)
        da = np.diff(a)
        off = a - s
        jit = np.abs(off - np.median(off))
        odd = int(np.sum(np.abs(ds - dt_set) > 0.1 * dt_set))
        print(f"  {topic}: {s.size} samples, {s.size / args.duration:7.1f} /s wall "
              f"({s.size / args.duration / args.rate:.3f} of the set rate)")
        print(f"    stamp interval  ms: p50 {pct(ds, 50) * 1e3:6.3f}  p99 {pct(ds, 99) * 1e3:6.3f}"
              f"  max {ds.max() * 1e3:7.3f}  ({odd} not one sample)")
        print(f"    arrival interval ms: p50 {pct(da, 50) * 1e3:6.3f}  p99 "
              f"{pct(da, 99) * 1e3:6.3f}  max {da.max() * 1e3:7.3f}")
        print(f"    arrival jitter   ms: p50 {pct(jit, 50) * 1e3:6.3f}  p99 "
              f"{pct(jit, 99) * 1e3:6.3f}  max {jit.max() * 1e3:7.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
