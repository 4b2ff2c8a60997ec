"""A speed controller for the simulated rig: PI on the upper-disc speed, which it
differentiates from the encoder angle itself. Copy it, change the law, run it beside
``drill-rig up --config torsional`` (``--lockstep`` makes the plant wait for it).

    python speed_controller.py --ros-args -p setpoint:=5.0
"""
import math

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import JointState


class SpeedController(Node):
    def __init__(self):
        super().__init__("speed_controller")
        self.setpoint = self.declare_parameter("setpoint", 5.0).value   # rad/s
        self.kp, self.ki, self.limit = 1.0, 0.5, 5.0    # V s/rad, V/rad, V (voltage_limit)
        self.last, self.omega, self.integral = None, 0.0, 0.0
        self.pub = self.create_publisher(JointState, "joint_commands", 10)
        self.create_subscription(JointState, "joint_states", self.on_sample, 1000)

    def on_sample(self, msg):
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9         # s
        theta_u = msg.position[msg.name.index("upper_disc")]                 # rad
        if self.last is not None:                        # differentiate, 20 Hz low-pass
            dt = t - self.last[0]
            a = math.exp(-2 * math.pi * 20.0 * dt)
            self.omega = a * self.omega + (1 - a) * (theta_u - self.last[1]) / dt
            e = self.setpoint - self.omega
            u = self.kp * e + self.ki * self.integral
            if abs(u) < self.limit:                      # anti-windup
                self.integral += e * dt
        else:
            u = 0.0
        self.last = (t, theta_u)
        u = max(-self.limit, min(self.limit, u))
        # the answer to this sample: its stamp, the voltage in effort
        self.pub.publish(JointState(header=msg.header, name=["upper_disc"], effort=[u]))


def main():
    rclpy.init()
    try:
        rclpy.spin(SpeedController())
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


if __name__ == "__main__":
    main()
