"""Closed loop over topics: lock-step throughput and real-time latency of the controller node.

    .venv/bin/python bench/bench_closed_loop.py [--law soft_torque] [--duration 10]
                                                [--setpoint 5] [--config torsional]

Three runs, each a plant and a ``controller`` node (drill_rig.nodes.controller) in their
own processes (``drill_rig.processes``), no filter or recorder, the law from rest to
``--setpoint`` rad/s:

1. **lock-step, 1 kHz control**: plant in simulated time with ``lockstep:=true``, the
   controller answering every sample (period 0.001 s on the 1 kHz plant);
2. **lock-step, 100 Hz control**: the same with period 0.01 s (``lockstep_period``
   0.01: the plant waits for every 10th sample);
3. **real time, 1 kHz control**: the plant follows the wall clock.

For 1 and 2 the throughput is the plant time advanced per wall second over the timed
window (``--duration`` wall s after the first sample), from the plant's ``/diagnostics``
(``sim_time_s``, 1 Hz); printed as the real-time factor (the ratio to the real-time
baseline) and as the ratio to the same law closed around the same plant in-process
(``drill_sim.control.closed_loop.run_closed_loop``, timed in this run: the cost the
topics add). Targets: >= 2x real time at 1 kHz control (5x stretch), >= 5x at 100 Hz.

For 3 the latency from the stamp of sample k to the tick whose applied voltage
(``joint_states.effort[0]``, the voltage of each tick) first equals the answer to k
(``joint_commands``): p50/p99/max in ms of plant time (1 ms = the next tick, the least
possible), and the fraction of answers that acted at all (the others were superseded
by a later answer for the same tick), among the answers whose next tick the probe
received (its reader is best effort, as a controller's is); the plant's own counts
beside it.

Prints ``uptime`` first: the machine is shared, and the figures move with its load.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drill_rig import interface as itf  # noqa: E402

READY_S = 90.0


def _in_process(config: str, law_name: str, setpoint: float, period: float,
                seconds: float) -> float:
    """Plant seconds per wall second of run_closed_loop (the same law and plant)."""
    from drill_sim.control.closed_loop import run_closed_loop
    from drill_sim.control.laws import make_controller
    from drill_sim.model.parameters import load_parameters
    from drill_sim.rig.plant import RigPlant

    params = load_parameters(config)
    plant = RigPlant(params, rate=1000.0)
    law = make_controller(law_name, period, params.voltage_limit, setpoint=setpoint)
    t0 = time.perf_counter()
    run_closed_loop(plant, law, seconds)
    return seconds / (time.perf_counter() - t0)


class Probe:
    """A node of our own: /diagnostics (sim_time_s with the wall time it came), and in
    real time joint_states and joint_commands as serialized bytes."""

    def __init__(self, domain: int, samples: bool):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("bench_probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.diag: list[tuple[float, float]] = []
        self.counts: dict[str, int] = {}      # the plant's command counts, last reported
        self.node.create_subscription(DiagnosticArray, itf.DIAGNOSTICS, self._on_diag, 10)
        self.states: list[bytes] = []
        self.commands: list[bytes] = []
        if samples:
            qos = itf.sensor_qos()
            qos.depth = 50_000
            self.node.create_subscription(JointState, itf.JOINT_STATES, self.states.append,
                                          qos, raw=True)
            self.node.create_subscription(JointState, itf.JOINT_COMMANDS,
                                          self.commands.append, qos, raw=True)

    def _on_diag(self, msg) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if "sim_time_s" in values:
                self.diag.append((time.monotonic(), float(values["sim_time_s"])))
                self.counts = {k[len("commands_"):]: int(v) for k, v in values.items()
                               if k.startswith("commands_")}

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def _run(domain: int, config: str, law: str, setpoint: float, period: float,
         lockstep: bool, duration: float) -> dict:
    from drill_rig.processes import ProcessGroup

    probe = Probe(domain, samples=not lockstep)
    plant_ros = ["-p", "command_timeout:=5.0"]
    plant_args = ["--config", config]
    if lockstep:
        plant_args.append("--sim-time")
        plant_ros += ["-p", "lockstep:=true", "-p", f"lockstep_period:={period!r}",
                      "-p", "pace_topic:=''"]
    out: dict = {}
    try:
        with ProcessGroup(domain_id=domain) as group:
            ctl = group.start("controller", ["--controller", law, "--period", repr(period),
                                             "--setpoint", repr(setpoint)],
                              ros_args=["-p", "use_sim_time:=true"] if lockstep else [])
            ctl.wait_ready(READY_S)
            plant = group.start("plant", plant_args, ros_args=plant_ros)
            plant.wait_status("ready", READY_S)
            probe.spin(2.0)                                  # past the start
            n0 = len(probe.diag)
            probe.spin(duration)
            window = probe.diag[max(n0 - 1, 0):]
            if len(window) >= 2:
                (w0, s0), (w1, s1) = window[0], window[-1]
                out["rtf"] = (s1 - s0) / (w1 - w0)
            out["counts"] = dict(probe.counts)
            out["codes"] = group.stop_all()
    finally:
        probe.close()
    if not lockstep:
        out.update(_latency(probe.states, probe.commands))
    return out


def _latency(states: list[bytes], commands: list[bytes]) -> dict:
    """Sample stamp -> first tick applying that answer, ms of plant time. An answer
    whose next tick the probe did not receive (its best-effort reader lost it, or the
    run ended) is counted apart ("unseen"), not as an answer that never acted."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    def stamp_ns(m):
        return m.header.stamp.sec * 10**9 + m.header.stamp.nanosec

    ticks = [deserialize_message(d, JointState) for d in states]
    tick_ns = np.array([stamp_ns(m) for m in ticks], np.int64)
    applied = np.array([m.effort[0] if len(m.effort) else np.nan for m in ticks])
    step = int(np.median(np.diff(tick_ns))) if tick_ns.size > 1 else 0
    lat, unseen = [], 0
    for d in commands:
        m = deserialize_message(d, JointState)
        k_ns, u = stamp_ns(m), m.effort[0]
        i = int(np.searchsorted(tick_ns, k_ns, side="right"))
        if i >= tick_ns.size or abs(tick_ns[i] - k_ns - step) > step // 2:
            unseen += 1
            continue
        hits = np.flatnonzero(applied[i:i + 200] == u)
        if hits.size:
            lat.append((tick_ns[i + hits[0]] - k_ns) * 1e-6)
    lat = np.array(lat)
    out = {"answers": len(commands) - unseen, "unseen": unseen, "applied": lat.size,
           "lost_ticks": int(np.sum(np.round(np.diff(tick_ns) / step) - 1)) if step else 0}
    if lat.size:
        out.update(p50=np.percentile(lat, 50), p99=np.percentile(lat, 99), max=lat.max())
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--law", default="soft_torque")
    p.add_argument("--setpoint", type=float, default=5.0)
    p.add_argument("--config", default="torsional")
    p.add_argument("--duration", type=float, default=10.0, help="timed wall s per run")
    p.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", 0)) + 7)
    a = p.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    print("uptime:", subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    print(f"law {a.law}, set-point {a.setpoint:g} rad/s, {a.config}, 1 kHz plant, "
          f"{a.duration:g} s timed per run\n")
    rows = []
    for label, period, lockstep in (("lock-step, 1 kHz control", 0.001, True),
                                    ("lock-step, 100 Hz control", 0.01, True)):
        base = _in_process(a.config, a.law, a.setpoint, period, 5.0)
        got = _run(a.domain, a.config, a.law, a.setpoint, period, lockstep, a.duration)
        rtf = got.get("rtf", float("nan"))
        target = 2.0 if period == 0.001 else 5.0
        rows.append((label, rtf, base, target, got["codes"]))
        print(f"{label:27s} {rtf:6.2f}x real time   in-process {base:6.2f}x   "
              f"ROS / in-process {rtf / base:5.2f}   target >= {target:g}x: "
              f"{'PASS' if rtf >= target else 'MISS'}   exit codes {got['codes']}", flush=True)
    got = _run(a.domain, a.config, a.law, a.setpoint, 0.001, False, a.duration)
    if "p50" in got:
        print(f"{'real time, 1 kHz control':27s} {got.get('rtf', float('nan')):6.2f}x real "
              f"time   latency sample -> applied tick: p50 {got['p50']:.1f} ms, p99 "
              f"{got['p99']:.1f} ms, max {got['max']:.1f} ms; {got['applied']} of "
              f"{got['answers']} answers applied (not counted: {got['unseen']} whose next "
              f"tick the probe lost or did not wait for; it lost {got['lost_ticks']} "
              f"ticks); the plant's counts {got['counts']}   "
              f"exit codes {got['codes']}")
    else:
        print(f"real time: no answer was applied ({got})")
    print("uptime:", subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    return 0


if __name__ == "__main__":
    sys.exit(main())
