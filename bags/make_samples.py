#!/usr/bin/env python3
"""Make the sample bags in bags/ with the node suite over DDS: `python bags/make_samples.py`.

For each sample: a recorder (``--sim-time --compress``), the filter and the plant
(``--sim-time --rate RATE --real-time-factor RTF``) run as separate processes
(drill_rig.processes) on a private ROS domain; this script's own node plays the voltage
schedule into ``motor_voltage`` against the plant's /clock (and repeats the current
voltage every 0.2 s of plant time, the plant's command timeout heartbeat). The schedule
starts (its t = 0) once the recorder and the filter have been matched to the plant for a
second; until then the rig rests at 0 V, so the bag starts with a short 0 V lead-in. When
the plant's time passes the end of the schedule, the plant and filter are stopped, then
the recorder, which closes the bag. The bags are then read back (drill_sim.io.bags) and their size
printed.

    python bags/make_samples.py [--only NAME] [--out DIR] [--domain ID]

The rate is lowered from the rig's 1 kHz to keep each bag under 5 MB (the 200 rad/s =
31.8 Hz velocity filter is still well below the Nyquist frequency).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from drill_rig import interface  # noqa: E402
from drill_rig.processes import ProcessGroup  # noqa: E402


@dataclass
class Sample:
    name: str
    config: str
    schedule: list[tuple[float, float]]   # (t start in s of plant time, u in V)
    duration: float                        # s of plant time
    rate: float = 200.0                    # Hz
    rtf: float = 2.0                       # simulated seconds per wall second
    topics: str | None = None              # recorder --topics (None: its default set)
    note: str = ""


#: torsional samples leave out the lateral topics (all zero) and the true state, to stay
#: small; the full-model sample records everything
TORSIONAL_TOPICS = ",".join([
    interface.MOTOR_VOLTAGE, interface.APPLIED_VOLTAGE, interface.JOINT_STATES,
    interface.BRAKE_FORCE, interface.JOINT_STATES_FILTERED, interface.CLOCK,
    interface.DIAGNOSTICS])
#: the sweep keeps what the bifurcation analysis needs (no brake force), to stay small
SWEEP_TOPICS = ",".join(t for t in TORSIONAL_TOPICS.split(",") if t != interface.BRAKE_FORCE)


SAMPLES = [
    Sample("torsional_3V", "torsional", [(0.0, 3.0)], 40.0, topics=TORSIONAL_TOPICS,
           note="torsional model (table 4.1), 3 V from rest: stick-slip limit cycle"),
    Sample("full_3V", "full", [(0.0, 3.0)], 40.0,
           note="full model (table 5.1), 3 V from rest: stick-slip with lateral whirl "
                "(LVDTs)"),
    Sample("torsional_upsweep", "torsional",
           [(0.0, 2.0), (45.0, 3.0), (80.0, 4.0), (115.0, 5.0)], 150.0,
           topics=SWEEP_TOPICS,
           note="torsional up-sweep 2-3-4-5 V (45 s, then 35 s steps): stick-slip at 2 and "
                "3 V, equilibrium at 4 and 5 V (above fold E, 3.835 V)"),
]


#: s of plant time at 0 V before the schedule starts: the plant's clock waits for the
#: recorder and filter (wait_for_subscribers), so without it the schedule began at once
LEAD_IN_S = 2.0


def command_schedule(sample: Sample, domain_id: int, timeout: float) -> tuple[float, float]:
    """Publish the schedule's voltages against the plant's /clock, relative to the plant
    time t_start at which the recorder and the filter have been matched to the plant
    for a second, and at least LEAD_IN_S (0 V before: the rig rests); returns
    (t_start, t_end) of plant time."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        node = rclpy.create_node("sample_commander", context=ctx,
                                 parameter_overrides=[Parameter("use_sim_time", value=True)])
        pub = node.create_publisher(Float64, interface.MOTOR_VOLTAGE, interface.command_qos())
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        deadline = time.monotonic() + timeout
        matched_at = t_start = None
        t_sent, t, u = -1.0, 0.0, 0.0
        while time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)
            t = node.get_clock().now().nanoseconds * 1e-9
            if t_start is None:
                # recorder + filter on the plant's stream, the recorder on the filter's
                ready = (node.count_subscribers(interface.JOINT_STATES) >= 2
                         and node.count_subscribers(interface.JOINT_STATES_FILTERED) >= 1
                         and node.count_publishers(interface.JOINT_STATES_FILTERED) >= 1)
                if ready and matched_at is None:
                    matched_at = time.monotonic()
                if (matched_at is not None and time.monotonic() - matched_at > 1.0
                        and t >= LEAD_IN_S):
                    t_start = t
            if t_start is not None:
                rel = t - t_start
                if rel >= sample.duration:
                    return t_start, t
                u = [v for t0, v in sample.schedule if t0 <= rel][-1]
            if t - t_sent >= 0.2 or (t_start is not None and any(
                    t_sent < t_start + t0 <= t for t0, _ in sample.schedule)):
                pub.publish(Float64(data=float(u)))
                t_sent = t
        raise RuntimeError(f"{sample.name}: plant time {t:.1f} s after {timeout:g} s wall "
                           f"(start {t_start}); wanted {sample.duration:g} s")
    finally:
        rclpy.shutdown(context=ctx)


def make(sample: Sample, out: Path, domain_id: int) -> Path:
    bag = out / sample.name
    if bag.exists():
        shutil.rmtree(bag)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    with ProcessGroup(env=env, domain_id=domain_id, echo=None) as group:
        rec_args = ["--output", bag, "--sim-time", "--compress", "--split-duration", "60"]
        if sample.topics:
            rec_args += ["--topics", sample.topics]
        rec = group.start("recorder", rec_args, ready=r"recorder: recording")
        rec.wait_ready(30)
        group.start("filter", ros_args=["-p", "use_sim_time:=true"]).wait_ready(30)
        # no command timeout: a starved commander on a loaded machine must not drop the
        # voltage to 0 V mid-step (the schedule is still re-sent every 0.2 s)
        plant = group.start("plant", ["--config", sample.config, "--sim-time", "--rate",
                                      repr(sample.rate), "--real-time-factor",
                                      repr(sample.rtf), "--command-timeout", "0"],
                            ros_args=["-p", "wait_for_subscribers:=joint_states:2",
                                      # the full-model sample records the exact state too
                                      "-p", "publish_true_state:=true"])
        plant.wait_ready(30)
        t_start, t_end = command_schedule(sample, domain_id,
                                          timeout=60 + 5 * sample.duration / sample.rtf)
        codes = {}
        for proc in reversed(group.processes):   # plant, filter, then the recorder
            codes[proc.name] = proc.stop()
        if codes.get("recorder") != 0:
            raise RuntimeError(f"{sample.name}: recorder exited with {codes}:\n"
                               f"{rec.output(last=20)}")
        counts = [ln for ln in rec.output().splitlines() if ln.startswith("recorder: counts")]
    size = sum(f.stat().st_size for f in bag.iterdir())
    print(f"{sample.name}: schedule from {t_start:.2f} to {t_end:.2f} s of plant time, "
          f"{size / 1e6:.2f} MB; "
          f"{counts[-1] if counts else ''}", flush=True)
    return bag


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", help="make only this sample")
    p.add_argument("--out", default=str(HERE), help="folder for the bags (default bags/)")
    p.add_argument("--domain", type=int,
                   default=(int(os.environ.get("ROS_DOMAIN_ID", "42")) + 7) % 233)
    args = p.parse_args()
    from drill_sim.io.bags import read_record

    for sample in SAMPLES:
        if args.only and sample.name != args.only:
            continue
        bag = make(sample, Path(args.out), args.domain)
        rec = read_record(bag)
        print(f"  read back: {rec.t.size} samples, {rec.t[0]:.3f} .. {rec.t[-1]:.3f} s, "
              f"u {sorted(set(rec.u.round(6)))} V, lateral {'yes' if rec.x0 is not None else 'no'}"
              f" -- {sample.note}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
