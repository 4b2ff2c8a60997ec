"""Lock-step throughput of the plant node with a minimal controller in this process.

    PYTHONPATH=. .venv/bin/python bench/bench_lockstep_plant.py [--seconds 5] [--every 1 10]

Starts ``drill-rig plant --config torsional --lockstep`` (1 kHz) as a child process and
an rclpy node here that answers every ``every``-th joint_states sample on joint_commands
(raw CDR in and out, a constant 3 V: the cost of the controller's own law is not in
it), and prints per ``every`` the plant ticks per wall second over ``--seconds`` s
(= the real-time factor at 1 kHz), the answers per second, and the plant's command counts
from /diagnostics. It measures the plant side of the loop (the plant's wait, DDS, one
Python subscriber); ``drill-rig up --lockstep --controller`` adds the controller node's
own cost. Print ``uptime`` beside the figures: the machine is shared.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import time

from drill_rig import interface
from drill_rig.processes import start_node
from drill_rig.transport import cdr

DOMAIN = int(os.environ.get("ROS_DOMAIN_ID", "0"))


def run(every: int, seconds: float) -> dict:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState

    period = every / 1000.0
    proc = start_node("plant", ["--config", "torsional", "--lockstep", "--ros-args", "-p",
                                f"lockstep_period:={period if every > 1 else 0.0}"],
                      domain_id=DOMAIN)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN)
    node = rclpy.create_node("bench_controller", context=ctx)
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    tpl_in, tpl_out = cdr.template(interface.JOINT_STATES), cdr.template(interface.JOINT_COMMANDS)
    pub = node.create_publisher(JointState, interface.JOINT_COMMANDS, interface.command_qos())
    publish = pub.handle.publish_raw
    state = {"samples": 0, "answers": 0, "first": None, "last": None}
    diags = []

    def on_sample(data):
        sec, nanosec = tpl_in.decode_fixed(data)[:2]
        state["samples"] += 1
        stamp = sec * 1_000_000_000 + nanosec
        now = time.monotonic()
        if state["first"] is None:
            state["first"] = (now, stamp)
        state["last"] = (now, stamp)
        if round(stamp * 1e-6) % every == 0:
            publish(tpl_out.encode(sec=sec, nanosec=nanosec, effort=[[3.0]])[0])
            state["answers"] += 1

    qos = interface.sensor_qos()
    qos.depth = 50_000
    node.create_subscription(JointState, interface.JOINT_STATES, on_sample, qos, raw=True)
    node.create_subscription(DiagnosticArray, interface.DIAGNOSTICS, diags.append, 10)
    try:
        deadline = time.monotonic() + 60.0
        while state["first"] is None and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
        (w0, s0), (w1, s1) = state["first"], state["last"]
        values = {kv.key: kv.value for kv in diags[-1].status[0].values} if diags else {}
        return {"every": every, "ticks_per_s": (s1 - s0) * 1e-6 / (w1 - w0),
                "answers_per_s": state["answers"] / (w1 - w0),
                "counts": {k: values.get(f"commands_{k}") for k in
                           ("received", "applied", "superseded", "late")}}
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        proc.stop()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--seconds", type=float, default=5.0)
    p.add_argument("--every", type=int, nargs="+", default=[1, 10])
    args = p.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    for every in args.every:
        r = run(every, args.seconds)
        print(f"control every {every} tick(s): {r['ticks_per_s']:.0f} plant ticks/s "
              f"({r['ticks_per_s'] / 1000:.2f}x real time at 1 kHz), "
              f"{r['answers_per_s']:.0f} answers/s; plant counts {r['counts']}")
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())


if __name__ == "__main__":
    main()
