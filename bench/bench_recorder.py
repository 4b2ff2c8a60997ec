#!/usr/bin/env python3
"""Lossless throughput of ``drill-rig recorder``, against a bare counting subscriber.

    .venv/bin/python bench/bench_recorder.py [--rates 2000,5000,10000,20000] [--seconds 3]

A publisher process sends sensor_msgs/JointState (2 joints, interface.sensor_qos()) on
/joint_states at each rate for the given time. The receiver is either

* the baseline: a process with the recorder's subscription (raw=True, same QoS and queue
  depth, EventsExecutor) that only counts, or
* the recorder (``drill-rig recorder --topics joint_states``) writing the bag,

each started fresh per run. Printed per rate: messages published, received, lost, and
whether the bag read back holds every message. The figure of merit is the highest rate
each receiver takes without loss, and its ratio recorder / baseline (same machine, same
run). Everything runs on ROS_DOMAIN_ID (+ 9) with local discovery. The figures depend on
how busy the machine is: run it on an otherwise idle one.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from drill_rig.processes import start_node  # noqa: E402

PUBLISHER = textwrap.dedent("""
    import sys, time, rclpy
    from sensor_msgs.msg import JointState
    from drill_rig import interface
    rate, seconds = float(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("bench_publisher")
    pub = node.create_publisher(JointState, interface.JOINT_STATES, interface.sensor_qos())
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(1.5)
    msg = JointState(); msg.name = list(interface.JOINTS)
    n = int(rate * seconds)
    failed = 0
    t0 = time.perf_counter()
    for k in range(n):
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1000, 10**9)
        msg.position = [k * 1e-6, -k * 1e-6]
        try:
            pub.publish(msg)
        except Exception:      # reliable writer full: the receiver is not keeping up
            failed += 1
        while time.perf_counter() < t0 + (k + 1) / rate:
            pass
    print(json.dumps({"published": n - failed, "failed": failed,
                      "seconds": time.perf_counter() - t0}), flush=True)
    time.sleep(1.0)
""").replace("import sys,", "import json, sys,")

COUNTER = textwrap.dedent("""
    import json, signal, rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState
    from drill_rig import interface
    from drill_rig.nodes.recorder import RECORDER_QUEUE_DEPTH
    stop = []
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("bench_counter")
    qos = interface.sensor_qos(); qos.depth = RECORDER_QUEUE_DEPTH
    count = [0]
    def cb(data):
        count[0] += 1
    node.create_subscription(JointState, interface.JOINT_STATES, cb, qos, raw=True)
    ex = EventsExecutor(); ex.add_node(node)
    print("counter: ready", flush=True)
    while not stop:
        ex.spin_once(timeout_sec=0.2)
    last = -1
    while last != count[0]:
        last = count[0]
        for _ in range(15):
            ex.spin_once(timeout_sec=0.02)
    print("counter: counts " + json.dumps({"/joint_states": count[0]}), flush=True)
""")


def run(kind: str, rate: float, seconds: float, domain_id: int, tmp: Path) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    bag = tmp / f"{kind}_{int(rate)}"
    if kind == "recorder":
        rx = start_node("recorder", ["--output", bag, "--topics", "joint_states"],
                        domain_id=domain_id, ready=r"recorder: recording")
    else:
        from drill_rig.processes import NodeProcess, node_env

        rx = NodeProcess("counter", [sys.executable, "-c", COUNTER],
                         node_env(domain_id=domain_id), ready=r"counter: ready")
    try:
        rx.wait_ready(30)
        pub = subprocess.run([sys.executable, "-c", PUBLISHER, str(rate), str(seconds)],
                             env=env, capture_output=True, text=True, timeout=120)
        if pub.returncode != 0:
            raise RuntimeError(f"publisher failed: {pub.stderr[-2000:]}")
        sent = json.loads(pub.stdout.strip().splitlines()[-1])
    finally:
        rx.stop(timeout=20)
    line = next(ln for ln in rx.output().splitlines() if ": counts " in ln)
    got = json.loads(line.split(": counts ", 1)[1])["/joint_states"]
    out = {"kind": kind, "rate": rate, "published": sent["published"],
           "failed": sent["failed"],
           "achieved_rate": sent["published"] / sent["seconds"], "received": got,
           "lost": sent["published"] - got}
    if kind == "recorder":
        from rosbags.highlevel import AnyReader

        with AnyReader([bag]) as reader:
            out["in_bag"] = reader.message_count
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rates", default="2000,5000,10000,20000")
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--domain", type=int,
                   default=(int(os.environ.get("ROS_DOMAIN_ID", "42")) + 9) % 233)
    args = p.parse_args()
    rates = [float(r) for r in args.rates.split(",")]
    best = {"baseline": 0.0, "recorder": 0.0}
    with tempfile.TemporaryDirectory() as tmp:
        for rate in rates:
            for kind in ("baseline", "recorder"):
                r = run(kind, rate, args.seconds, args.domain, Path(tmp))
                bag = f", {r['in_bag']} in the bag" if "in_bag" in r else ""
                failed = f" ({r['failed']} publish calls refused)" if r["failed"] else ""
                print(f"{kind:8s} {rate:8.0f} msg/s (achieved {r['achieved_rate']:8.0f}): "
                      f"published {r['published']}{failed}, received {r['received']}, lost "
                      f"{r['lost']}{bag}", flush=True)
                if r["lost"] == 0 and not r["failed"] and \
                        r.get("in_bag", r["published"]) == r["published"]:
                    best[kind] = max(best[kind], r["achieved_rate"])
    print(f"lossless up to: baseline {best['baseline']:.0f} msg/s, recorder "
          f"{best['recorder']:.0f} msg/s (ratio recorder/baseline "
          f"{best['recorder'] / best['baseline'] if best['baseline'] else float('nan'):.2f})"
          f" over {args.seconds:g} s bursts")
    return 0


if __name__ == "__main__":
    sys.exit(main())
