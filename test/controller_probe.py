"""A test-side controller for the closed-loop tests of the plant: answers joint_states
samples on joint_commands (or motor_voltage), in the test process or as a subprocess.

Not a test module. :class:`ControllerProbe` lives in its own rclpy Context on the given
domain (a ros_harness.Probe); it keeps every sample it receives (stamp in ns, the two
encoder angles, the applied voltage the plant reports in effort[0]) and every answer it
sends. ``python controller_probe.py DOMAIN [--voltage V | --law NAME] [--sleep S]``
runs one until it is killed (the killed-controller test).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable

from ros_harness import Probe

from drill_rig import interface
from drill_rig.transport import cdr


class ControllerProbe(Probe):
    """Answers the samples k with k % ``every`` == 0 (k = round(t * rate)) with
    ``answer(t, theta_u, theta_l)`` (V) on ``topic`` (JOINT_COMMANDS stamped with the
    sample, or MOTOR_VOLTAGE; None: listen only); ``sleep`` wall s after each answer (a
    slow controller).
    ``epoch_ns``: the plant's stamp epoch (real time), so that t is plant time."""

    def __init__(self, domain: int, answer: Callable[[float, float, float], float],
                 rate: float = 1000.0, every: int = 1, sleep: float = 0.0,
                 topic: str | None = interface.JOINT_COMMANDS, name: str = "test_controller",
                 epoch_ns: int = 0):
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64

        super().__init__(domain, name)
        self.answer, self.rate, self.every, self.sleep = answer, rate, every, sleep
        self.topic, self.epoch_ns = topic, epoch_ns
        self.samples: list[tuple[int, float, float, float]] = []   # stamp ns, angles, effort
        self.sent: dict[int, float] = {}                           # stamp ns -> V
        self._in = cdr.template(interface.JOINT_STATES)
        self._out = cdr.template(interface.JOINT_COMMANDS)
        self._volt = cdr.template(interface.MOTOR_VOLTAGE)
        self.enabled = topic is not None
        if topic is not None:
            self.pub = self.node.create_publisher(
                JointState if topic == interface.JOINT_COMMANDS else Float64, topic,
                interface.command_qos())
            self._publish = self.pub.handle.publish_raw
            # subscribe once our answers reach the plant: DDS matches the two ends of a
            # topic one after the other, and an answer sent before our writer has
            # matched the plant's reader is lost (a lock-step plant starts when it sees
            # a command publisher and a joint_states subscriber)
            self.spin_until(lambda: self.pub.get_subscription_count() > 0, 60.0,
                            f"the plant to subscribe to {topic}")
        qos = interface.sensor_qos()
        qos.depth = 50_000
        self.node.create_subscription(JointState, interface.JOINT_STATES, self._on_sample, qos,
                                      raw=True)

    def _on_sample(self, data: bytes) -> None:
        fixed = self._in.decode_fixed(data)
        if fixed is None:
            head, _, position, _, effort = cdr.decode_joint_state(data)
            fixed = (head.sec, head.nanosec, *position, *(effort or (float("nan"),) * 2))
        sec, nanosec, theta_u, theta_l, effort = fixed[:5]
        stamp = sec * 1_000_000_000 + nanosec
        self.samples.append((stamp, theta_u, theta_l, effort))
        k = round((stamp - self.epoch_ns) * 1e-9 * self.rate)
        if not self.enabled or k % self.every:
            return
        # the tick's time as the plant computes it (k / rate), not the rounded stamp
        u = float(self.answer(k / self.rate, theta_u, theta_l))
        if self.topic == interface.JOINT_COMMANDS:
            msg = self._out.encode(sec=sec, nanosec=nanosec, effort=[[u]])[0]
        else:
            msg = self._volt.encode(data=[u])[0]
        self._publish(msg)
        self.sent[stamp] = u
        if self.sleep:
            time.sleep(self.sleep)

    def _progress(self) -> str:
        return f" ({len(self.samples)} samples, {len(self.sent)} answers)"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("domain", type=int)
    p.add_argument("--voltage", type=float, default=3.0)
    p.add_argument("--sleep", type=float, default=0.0)
    p.add_argument("--seconds", type=float, default=120.0, help="exit after this long")
    args = p.parse_args(argv)
    probe = ControllerProbe(args.domain, lambda t, a, b: args.voltage, sleep=args.sleep,
                            name=f"test_controller_{os.getpid()}")
    print("controller: answering", flush=True)
    try:
        probe.spin_for(args.seconds)
    finally:
        probe.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
