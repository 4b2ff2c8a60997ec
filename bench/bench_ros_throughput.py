"""Sustained simulated-time throughput of plant -> filter -> recorder at a 1 kHz sample rate.

    .venv/bin/python bench/bench_ros_throughput.py [--factors 1,5,10,0] [--duration 20]
                                                   [--rate 1000] [--config torsional]
                                                   [--true-state]

For each real-time factor (simulated seconds per wall second; 0 = unpaced: the plant runs
as fast as the filter's output stamps let it) the recorder, filter and plant are started
as separate processes in simulated time (``drill_rig.experiment_cli.start_plants``), the plant
is driven at 1 V (stick-slip, so every stream changes), and after ``--duration`` wall
seconds everything is stopped by PID (plant first, recorder last, so the bag holds all
that was published). Then, per sensor topic, the samples the plant/filter published
between the first and the last recorded stamp (stamps are exact multiples of 1/rate) are
compared with the samples in the bag: lost = published - recorded, plus duplicates.

Samples at the ends of the run (a topic's first/last recorded stamp short of the others':
the plant was stopped while the recorder was behind) are shown apart from losses inside
the run, per end. Printed: the achieved real-time factor (ratio of simulated to wall
time, i.e. the ratio to the real-time baseline: the bag's simulated span over the timed
window, which includes the plant's stop), the sustained factor (the plant's /clock, as
received by the bench, against the wall clock from 1 s into the window to the stop: the
figure judged against the target), the sample rate through the chain
(messages/s of wall time per topic), the losses per topic, whether the bag holds every
sample, and the CPU time of each process over the timed window (cores, and s per 1000
samples, i.e. per 1000 ticks of the plant: CPU is what limits three processes on two
cores), their sum per simulated second and the factor that bounds on idle cores. The
target: >= 5x real time with zero lost samples and every sample in the bag.

The plant publishes its sensor streams (encoders, LVDTs, brake force) as by default;
``--true-state`` adds the sixth 1 kHz stream ``joint_states_true`` (the simulator's exact
state, plant parameter ``publish_true_state``), recorded and counted like the others.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drill_rig import interface as itf  # noqa: E402

CHECKED = (itf.JOINT_STATES, itf.LATERAL_DISPLACEMENT, itf.BRAKE_FORCE, itf.TRUE_STATE,
           itf.JOINT_STATES_FILTERED, itf.LATERAL_FILTERED)


def drive(ns: str, voltage: float, stop: threading.Event, context, clock: list) -> None:
    """Publish ``voltage`` on <ns>/motor_voltage every 50 ms (wall) until ``stop``, and
    note (wall time, simulated time) of each /clock message (at most clock_hz, 100, per
    simulated and per wall second) in ``clock``: the plant's progress against the wall
    clock."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64

    node = Node("bench_driver", context=context)
    pub = node.create_publisher(Float64, f"{ns}/{itf.MOTOR_VOLTAGE}", itf.command_qos())
    node.create_subscription(Clock, itf.CLOCK, lambda m: clock.append(
        (time.monotonic(), m.clock.sec + 1e-9 * m.clock.nanosec)), 100)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(node)
    next_pub = 0.0
    while not stop.is_set():
        if time.monotonic() >= next_pub:
            pub.publish(Float64(data=voltage))
            next_pub = time.monotonic() + 0.05
        ex.spin_once(timeout_sec=0.01)
    ex.remove_node(node)
    node.destroy_node()


def sustained_factor(clock: list, t_from: float, t_to: float) -> float:
    """Simulated seconds per wall second between wall times t_from and t_to, from the
    (wall, simulated) /clock samples nearest each; NaN without samples in the window."""
    pts = [(w, c) for w, c in clock if t_from <= w <= t_to]
    if len(pts) < 2 or pts[-1][0] - pts[0][0] <= 0:
        return float("nan")
    return (pts[-1][1] - pts[0][1]) / (pts[-1][0] - pts[0][0])


def checked(true_state: bool) -> tuple[str, ...]:
    """The counted topics: joint_states_true only when the plant publishes it."""
    return tuple(t for t in CHECKED if true_state or t != itf.TRUE_STATE)


def stamps_of(bag_dir: Path, ns: str, topics) -> dict[str, np.ndarray]:
    """Header stamps (s) per checked topic in the bag."""
    from drill_sim.io.bags import open_bag

    bag = open_bag(bag_dir)
    out = {}
    for topic in topics:
        name = f"{ns}/{topic}"
        if name not in bag.topics:
            out[topic] = np.zeros(0)
            continue
        ts = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
              for _, _, m in bag.decoded([name])]
        out[topic] = np.asarray(ts)
    return out


def cpu_seconds(pid: int) -> float:
    """User + system CPU time (s) of process ``pid`` so far, all threads (/proc/PID/stat)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def thread_cpu(pid: int) -> dict[str, float]:
    """CPU time (s) per thread name of process ``pid`` (threads of one name summed):
    'python' is the interpreter's thread, 'dds.*' are Fast DDS's (receive, events)."""
    out: dict[str, float] = {}
    try:
        tasks = list(Path(f"/proc/{pid}/task").iterdir())
    except OSError:
        return out
    for task in tasks:
        try:
            text = (task / "stat").read_text()
        except OSError:
            continue
        name = text[text.index("(") + 1:text.rindex(")")]
        name = name.split(".")[0] + "." + name.split(".")[1] if name.startswith("dds.") else name
        fields = text.rsplit(")", 1)[1].split()
        out[name] = out.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / os.sysconf(
            "SC_CLK_TCK")
    return out


def run(factor: float, duration: float, rate: float, config: str, tmp: Path,
        true_state: bool = False) -> dict:
    import rclpy

    from drill_rig.experiment_cli import start_plants

    ns = "/bench"
    bag = tmp / f"rtf{factor:g}"
    ros_args = ["-p", f"real_time_factor:={float(factor)}"]
    group = start_plants(config, [ns], sim_time=True, bag=str(bag), rate=rate,
                         plant_ros_args=ros_args, experiment=False, true_state=true_state)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    stop = threading.Event()
    clock: list = []
    driver = threading.Thread(target=drive, args=(ns, 1.0, stop, ctx, clock), daemon=True)
    driver.start()
    procs = {p.name: p for p in group.processes}
    try:
        t0 = time.monotonic()
        cpu0 = {name: cpu_seconds(p.pid) for name, p in procs.items()}
        th0 = {name: thread_cpu(p.pid) for name, p in procs.items()}
        time.sleep(duration)
        cpu1 = {name: cpu_seconds(p.pid) for name, p in procs.items()}
        th1 = {name: thread_cpu(p.pid) for name, p in procs.items()}
        plant = procs["plant"]
        t_stop = time.monotonic()
        plant.stop()
        wall = time.monotonic() - t0
        time.sleep(1.0)             # let the filter and recorder take what is in flight
    finally:
        stop.set()
        driver.join(2.0)
        rclpy.shutdown(context=ctx)
        group.stop_all()
    topics = checked(true_state)
    st = stamps_of(bag / ns.strip("/"), ns, topics)
    # sustained: the plant's progress over the window after its first second (its
    # start-up and the stop's wait for acknowledgements left out)
    res = {"factor": factor, "wall": wall, "topics": {},
           "sustained": sustained_factor(clock, t0 + 1.0, t_stop),
           "cpu": {name: cpu1[name] - cpu0[name] for name in procs},
           "threads": {name: {t: c - th0[name].get(t, 0.0) for t, c in th1[name].items()}
                       for name in procs}}
    ks = {t: np.round(ts * rate).astype(np.int64) for t, ts in st.items() if ts.size >= 2}
    if not ks:
        return {**res, "sim": 0.0, "rtf": 0.0}
    k_lo = min(k.min() for k in ks.values())
    k_hi = max(k.max() for k in ks.values())
    for topic in topics:
        k = ks.get(topic, np.zeros(0, np.int64))
        unique = np.unique(k)
        if unique.size == 0:
            res["topics"][topic] = (0, 0, 0, 0, 0)
            continue
        published = int(unique[-1] - unique[0] + 1)
        # (published in the topic's span, lost inside it, duplicates, samples at the end
        # of the run that the plant published (other topics have them) but were not in
        # the bag when the plant was stopped)
        res["topics"][topic] = (published, published - unique.size, k.size - unique.size,
                                int(unique[0] - k_lo), int(k_hi - unique[-1]))
    res["sim"] = (k_hi - k_lo) / rate
    res["rtf"] = res["sim"] / wall
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--factors", default="1,5,10,0",
                    help="real-time factors to try (0 = unpaced, as fast as it goes)")
    ap.add_argument("--duration", type=float, default=20.0, help="wall seconds per factor")
    ap.add_argument("--rate", type=float, default=1000.0, help="sample rate, Hz")
    ap.add_argument("--config", default="torsional")
    ap.add_argument("--true-state", action="store_true",
                    help="the plant also publishes joint_states_true (publish_true_state)")
    ap.add_argument("--threads", action="store_true",
                    help="also print each process's CPU per sample by thread")
    args = ap.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    factors = [float(f) for f in args.factors.split(",")]
    print(f"plant -> filter -> recorder, {args.config}, {args.rate:g} Hz, sim time, "
          f"{args.duration:g} s wall per factor (ROS_DOMAIN_ID "
          f"{os.environ.get('ROS_DOMAIN_ID', '0')}, load {os.getloadavg()[0]:.1f})")
    best = None
    with tempfile.TemporaryDirectory(prefix="bench_ros_") as tmp:
        for f in factors:
            r = run(f, args.duration, args.rate, args.config, Path(tmp), args.true_state)
            lost = sum(v[1] for v in r["topics"].values())
            dup = sum(v[2] for v in r["topics"].values())
            label = "unpaced" if f == 0 else f"{f:g}x requested"
            print(f"  {label:14s}: {r['sim']:7.1f} s simulated in {r['wall']:5.1f} s wall = "
                  f"{r['rtf']:5.2f}x real time, {r['rtf'] * args.rate:7.0f} samples/s per "
                  f"topic; lost {lost}, duplicated {dup}")
            print(f"      sustained (the plant's /clock against the wall clock, from 1 s "
                  f"after the start to the stop): {r['sustained']:5.2f}x real time")
            short = 0
            for topic, (pub, lo, du, head, tail) in r["topics"].items():
                print(f"      {topic:24s} published {pub:7d}  lost {lo:5d}  dup {du}  "
                      f"not in the bag at the start {head}, at the end {tail}")
                short += head + tail
            # CPU over the timed window, per 1000 samples (1000 ticks: one message on each
            # of the plant's and the filter's topics)
            samples = r["sim"] * args.rate
            cpu = "  ".join(f"{name} {c:5.2f} s ({c / r['wall']:4.2f} core, "
                            f"{1000 * c / samples if samples else float('nan'):5.3f} s/1000)"
                            for name, c in r["cpu"].items())
            print(f"      CPU: {cpu}")
            if r["sim"] > 0:
                # the three processes' CPU per simulated second bounds the factor on this
                # machine's cores; other load (another session's processes get their own
                # share of the CPU, whatever their nice value) keeps the run below it
                per_sim = sum(r["cpu"].values()) / r["sim"]
                cores = os.cpu_count() or 1
                print(f"      CPU of the three per simulated second {per_sim:.3f} s: at most "
                      f"{cores / per_sim:.1f}x real time on {cores} idle cores")
            if args.threads:
                for name, per in r["threads"].items():
                    print(f"        {name:8s} " + ", ".join(
                        f"{t} {1e6 * c / samples if samples else float('nan'):.0f} us"
                        for t, c in sorted(per.items(), key=lambda x: -x[1]) if c >= 0.01)
                          + " per sample")
            whole = "every sample" if short == 0 else f"{short} samples short at the ends"
            print(f"      the bag holds {whole} of {r['sim']:.1f} s")
            if (lost == 0 and dup == 0 and short == 0 and r["sim"] > 0
                    and (best is None or r["sustained"] > best)):
                best = r["sustained"]
    if best is None:
        print("no factor ran without losses and with every sample in the bag")
        return 1
    print(f"highest sustained real-time factor with zero lost samples and every sample in "
          f"the bag: "
          f"{best:.2f}x (target >= 5x: {'met' if best >= 5 else 'NOT met'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
