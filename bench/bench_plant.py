"""Real-time factor of the plant node in simulated-time mode (unpaced), with and without
subscribers, against the bare simulator in the same run.

    .venv/bin/python bench/bench_plant.py [--config torsional] [--rate 1000] [--seconds 10]
                                          [--voltage 3.0] [--domain 77]

Cases, each a fresh plant process (``drill-rig plant --sim-time``, real_time_factor 0 =
as fast as its reliable subscribers acknowledge / the filter's output follows):

* ``alone``: nobody subscribes to the sensor topics;
* ``1 subscriber``: a Python node (EventsExecutor, raw messages) takes joint_states;
* ``4 subscribers``: it takes the four stamped sensor topics of the plant;
* ``filter + 1``: the filter runs as its own process and the node takes its
  joint_states_filtered (the plant then follows the filter's stamps: pace_topic).

The real-time factor is the median of what the plant reports on /diagnostics (simulated
seconds per wall second, about once a second) after a warm-up; the subscriber counts the
samples it got and the gaps in their stamps (lost samples). The baseline of the same run:
``drill_sim.simulate.simulator.Simulator`` advanced in the same ticks in this process, without ROS.
"""

from __future__ import annotations

import argparse
import os
import statistics
import struct
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drill_rig import interface  # noqa: E402
from drill_rig.processes import ProcessGroup  # noqa: E402

WARMUP_S = 2.0


def bare_simulator(config: str, rate: float, seconds: float, voltage: float) -> float:
    """Real-time factor of the simulator alone in ticks of 1/rate (no sensors, no ROS)."""
    from drill_sim import load_parameters, make_model
    from drill_sim.model.inputs import Voltage
    from drill_sim.simulate.simulator import Simulator

    params = load_parameters(config)
    sim = Simulator(make_model(params), keep_dense=False)
    volt = Voltage.make(voltage, params.voltage_limit)
    n = int(seconds * rate)
    t0 = time.perf_counter()
    for k in range(1, n + 1):
        sim.advance(k / rate, volt)
    return seconds / (time.perf_counter() - t0)


def run_case(name: str, topics: list[str], with_filter: bool, args, domain: int) -> dict:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("bench_plant_probe", context=ctx)
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    rtf: list[float] = []
    node.create_subscription(
        DiagnosticArray, interface.DIAGNOSTICS,
        lambda m: rtf.append(float({kv.key: kv.value for kv in m.status[0].values}
                                   ["real_time_factor"])), 10)
    stamps: dict[str, list[float]] = {t: [] for t in topics}
    qos = interface.sensor_qos()
    qos.depth = 50_000

    def keep(box):
        def cb(data: bytes):
            sec, nsec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)
            box.append(sec + nsec * 1e-9)
        return cb

    types = {interface.LATERAL_DISPLACEMENT: "geometry_msgs.msg.Vector3Stamped",
             interface.BRAKE_FORCE: "geometry_msgs.msg.WrenchStamped"}
    for topic in topics:
        mod, cls = types.get(topic, "sensor_msgs.msg.JointState").rsplit(".", 1)
        msg_type = getattr(__import__(mod, fromlist=[cls]), cls) if topic in types \
            else JointState
        node.create_subscription(msg_type, topic, keep(stamps[topic]), qos, raw=True)
    pub = node.create_publisher(Float64, interface.MOTOR_VOLTAGE, interface.command_qos())
    with ProcessGroup(domain_id=domain) as group:
        if with_filter:
            group.start("filter").wait_ready(60)
        plant = group.start("plant", ["--config", args.config, "--sim-time", "--rate",
                                      str(args.rate), "--command-timeout", "0"])
        plant.wait_ready(60)
        end = time.monotonic() + 20
        while pub.get_subscription_count() == 0 and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        pub.publish(Float64(data=args.voltage))
        t_start = time.monotonic()
        while time.monotonic() - t_start < args.seconds + WARMUP_S:
            ex.spin_once(timeout_sec=0.05)
        group.stop_all()
    n_diag_warm = max(1, int(WARMUP_S))
    values = rtf[n_diag_warm:] or rtf
    out = {"case": name, "rtf": statistics.median(values) if values else float("nan"),
           "reports": len(values)}
    for topic, box in stamps.items():
        lost = sum(max(0, round((b - a) * args.rate) - 1) for a, b in zip(box, box[1:]))
        out[topic] = (len(box), lost)
    ex.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=ctx)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default="torsional")
    p.add_argument("--rate", type=float, default=1000.0, help="plant sample rate, Hz")
    p.add_argument("--seconds", type=float, default=10.0, help="wall s per case")
    p.add_argument("--voltage", type=float, default=3.0, help="V (3 V: stick-slip)")
    p.add_argument("--domain", type=int,
                   default=(int(os.environ.get("ROS_DOMAIN_ID", "42")) + 35) % 233)
    args = p.parse_args(argv)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    base = bare_simulator(args.config, args.rate, 5.0, args.voltage)
    print(f"{args.config}, {args.rate:g} Hz, {args.voltage:g} V; load average "
          f"{os.getloadavg()[0]:.1f}; nproc {os.cpu_count()}")
    print(f"baseline: bare simulator in {1e3 / args.rate:g} ms ticks, no ROS: "
          f"real-time factor {base:.1f}")
    sensors = [interface.JOINT_STATES, interface.LATERAL_DISPLACEMENT, interface.BRAKE_FORCE,
               interface.TRUE_STATE]
    cases = [("alone", [], False), ("1 subscriber", [interface.JOINT_STATES], False),
             ("4 subscribers", sensors, False),
             ("filter + 1", [interface.JOINT_STATES_FILTERED], True)]
    for name, topics, with_filter in cases:
        r = run_case(name, topics, with_filter, args, args.domain)
        got = ", ".join(f"{t}: {n} samples, {lost} lost" for t, (n, lost) in
                        ((k, v) for k, v in r.items() if isinstance(v, tuple)))
        print(f"{name:14s} real-time factor {r['rtf']:6.2f} (median of {r['reports']} "
              f"/diagnostics reports; {r['rtf'] / base:.2f} of the bare simulator)"
              + (f"; {got}" if got else ""), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
