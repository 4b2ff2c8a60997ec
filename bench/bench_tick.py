"""One closed-loop tick of the plant, in pieces: what a lock-step plant pays per answer.

    .venv/bin/python bench/bench_tick.py [--config torsional] [--ticks 3000]

A 1 kHz ``RigPlant`` on the ``soft_torque`` law from rest to 5 rad/s, a new command at
every tick (the closed loop at 1 kHz control), and the pieces of a tick timed on their
own over the same samples (median of 5 repetitions of ``--ticks`` calls each, us per
call):

* ``RigPlant.command`` + ``RigPlant.advance(1)``: the whole tick of the core;
* ``Sensors.read`` of one sample against the same sample through the array path (a
  read of two samples, per sample), and ``Trajectory.build`` of one row against two;
* ``Template.encode_one`` of one ``joint_states`` message against ``Template.encode``
  of a batch of one (drill_rig.transport.cdr), and ``PlantStreams.publish`` of one tick
  on rclpy publishers with one reader in this process, emptied between the
  repetitions (skipped without rclpy).

Last, a full garbage collection with the nodes' modules loaded, before and after
``gc.freeze()`` (what drill_rig.runner does once a node is built). Ratios are against
the array path measured in the same run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drill_sim.control.laws import make_controller  # noqa: E402
from drill_sim.model.parameters import load_parameters  # noqa: E402
from drill_sim.rig.plant import RigPlant  # noqa: E402
from drill_sim.simulate.simulator import Trajectory  # noqa: E402


def _median_us(fn, calls: int, repeat: int = 5, between=None) -> float:
    """Median over ``repeat`` runs of the wall time per call of ``fn(i)``, i < calls
    (``between()`` after each run, untimed)."""
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for i in range(calls):
            fn(i)
        runs.append((time.perf_counter() - t0) / calls * 1e6)
        if between is not None:
            between()
    return statistics.median(runs)


def core(config: str, ticks: int) -> None:
    params = load_parameters(config)
    plant = RigPlant(params, rate=1000.0)
    law = make_controller("soft_torque", 0.001, params.voltage_limit, setpoint=5.0)
    s = plant.advance(1)

    def tick(_):
        nonlocal s
        plant.command(plant.t, law.step(float(s.t[-1]), float(s.theta_u[-1]),
                                        float(s.theta_l[-1])))
        s = plant.advance(1)

    print(f"{config}: a closed-loop tick (command + advance(1), soft_torque answering "
          f"every tick): {_median_us(tick, ticks):.0f} us")
    # the pieces, on a stretch of the run's own states
    sim = plant.sim
    tr_t = np.array([plant.t, plant.t + 1e-3])
    Y = np.vstack([sim.y, sim.y])
    seg = np.zeros(2, int)
    segments = sim.segments[-1:]
    one = _median_us(lambda i: Trajectory.build(plant.model, tr_t[:1], Y[:1], seg[:1],
                                                segments), ticks)
    two = _median_us(lambda i: Trajectory.build(plant.model, tr_t, Y, seg, segments),
                     ticks) / 2
    print(f"  Trajectory.build   one row {one:6.1f} us   array path {two:6.1f} us per row "
          f"({two / one:.1f}x)")
    sensors = plant.sensors
    z = np.zeros(2)
    a = np.array([0.3, 0.31])
    one = _median_us(lambda i: sensors.read(tr_t[:1], a[:1], a[:1], a[:1], z[:1], z[:1]),
                     ticks)
    two = _median_us(lambda i: sensors.read(tr_t, a, a, a, z, z), ticks) / 2
    print(f"  Sensors.read       one sample {one:5.1f} us   array path {two:6.1f} us per "
          f"sample ({two / one:.1f}x)")


def transport(ticks: int) -> None:
    try:
        import rclpy
    except ImportError:
        print("transport: rclpy not installed, skipped")
        return
    from drill_rig import interface
    from drill_rig.transport import cdr
    from drill_rig.transport.plant_streams import PlantStreams
    from drill_rig.transport.raw_reader import RawReader

    tpl = cdr.template(interface.JOINT_STATES)
    one = _median_us(lambda i: tpl.encode_one(sec=1, nanosec=i, position=(0.1, 0.2),
                                              effort=(2.0, 0.0)), ticks)
    sec, nsec = np.array([1]), np.array([5])
    pos, eff = np.array([[0.1, 0.2]]), np.array([[2.0, 0.0]])
    batch = _median_us(lambda i: tpl.encode(sec=sec, nanosec=nsec, position=pos,
                                            effort=eff), ticks)
    print(f"  joint_states encode_one {one:5.1f} us   encode of a batch of one {batch:5.1f} us "
          f"({batch / one:.1f}x)")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    from rclpy.context import Context
    from rosgraph_msgs.msg import Clock

    context = Context()
    rclpy.init(context=context, domain_id=int(os.environ.get("ROS_DOMAIN_ID", "0")) + 9)
    try:
        node = rclpy.create_node("bench_tick", context=context)
        topics = (interface.JOINT_STATES, interface.LATERAL_DISPLACEMENT,
                  interface.BRAKE_FORCE, interface.TRUE_STATE, interface.APPLIED_VOLTAGE)
        pubs = {t: node.create_publisher(interface.topic_class(t), t,
                                         interface.queue_qos(t, 10_000)) for t in topics}
        pubs[interface.CLOCK] = node.create_publisher(Clock, interface.CLOCK, 10)
        reader = RawReader.for_topic(node, interface.JOINT_STATES, depth=10_000)
        time.sleep(0.5)                      # the subscription matched
        streams = PlantStreams(pubs)
        plant = RigPlant(load_parameters("torsional"), rate=1000.0)
        plant.command(0.0, 2.0)
        samples = [plant.advance(1) for _ in range(ticks)]
        # the reader is emptied after each run, as a controller takes every sample
        us = _median_us(lambda i: streams.publish(samples[i]), ticks, between=reader.take)
        print(f"  PlantStreams.publish of one tick (joint_states to one subscriber): "
              f"{us:.1f} us")
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def collector(repeat: int = 3) -> None:
    """A full garbage collection with the plant node's modules loaded (what a node has
    built when it starts spinning), before and after gc.freeze() (drill_rig.runner)."""
    import gc

    try:
        import drill_rig.nodes.controller  # noqa: F401
        import drill_rig.nodes.plant  # noqa: F401
    except ImportError:
        print("collector: rclpy not installed, skipped")
        return
    RigPlant(load_parameters("torsional"))      # the kernel loaded, as in the node

    def full_ms():
        t0 = time.perf_counter()
        gc.collect()
        return (time.perf_counter() - t0) * 1e3

    before = statistics.median(full_ms() for _ in range(repeat))
    n = len(gc.get_objects())
    gc.freeze()
    after = statistics.median(full_ms() for _ in range(repeat))
    gc.unfreeze()
    print(f"  full garbage collection with {n} start-up objects: {before:.1f} ms, "
          f"after gc.freeze() {after:.2f} ms")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default="torsional")
    p.add_argument("--ticks", type=int, default=3000)
    a = p.parse_args(argv)
    core(a.config, a.ticks)
    transport(a.ticks)
    collector()
    return 0


if __name__ == "__main__":
    sys.exit(main())
