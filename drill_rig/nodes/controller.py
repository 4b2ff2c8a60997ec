"""The controller node: any control law of :mod:`drill_sim.control.laws` over topics.

    drill-rig controller [--controller pi_speed] [--period S] [--rate HZ] [--setpoint W]
                         [--ros-args --params-file config/controllers.yaml
                          -p pi_speed.kp:=1.5 -p use_sim_time:=true]

It reads ``joint_states`` (the two encoder angles, as a controller of the real rig
does) and answers sample k with ``joint_commands`` (sensor_msgs/JointState, name
``[upper_disc]``, effort ``[u in V]``, header.stamp = the stamp of sample k), for exactly
the samples with k % N == 0, N = round(period * rate) (k = the plant's tick count,
round((stamp - stamp_epoch) * rate)). The plant applies the answer to sample k from
tick k+1 on; in lock-step mode it waits for it. The law is the same object the
in-process loop runs (:func:`drill_sim.control.closed_loop.run_closed_loop`), so a loop
tuned offline behaves the same over ROS.

Parameters (``ros2 param list /controller``; all can change at run time, bad values are
refused with a reason naming the value):

* ``controller``: the law (one of :func:`~drill_sim.control.laws.controller_names`);
  changing it starts that law from its reset state;
* ``period`` (s), ``rate`` (Hz, the plant's sample rate), ``voltage_limit`` (V, the
  amplifier's range: the law saturates there), ``stamp_epoch`` (s: in real time the
  plant's stamp epoch, 0 in simulated time);
* ``<law>.<tunable>`` for every tunable of every registered law (ROS nested names, as
  ros2_control controllers have them: ``pi_speed.setpoint``, ``pi_speed.kp``, ...);
  ``--params-file config/controllers.yaml`` sets them.

``speed_setpoint`` (std_msgs/Float64, rad/s) sets ``<law>.setpoint`` of the running law
(as ``ros2 param set`` would). The law's state is reset by the ``~/reset`` service
(std_srvs/Trigger), and by itself when the plant was reset or restarted: the stamps go
back, or both encoder angles return to exactly 0 (the rig at rest) from a moving sample.

Speed: samples arrive as serialized bytes (an executor callback on a ``raw``
subscription, no rclpy message objects), are decoded with the plant's CDR template and
answered from a byte template of our own (:mod:`drill_rig.transport.cdr`), so one
answer costs a few tens of microseconds of Python (``bench/bench_closed_loop.py``).

Status (``~/status``): "starting", then "ready" once ``joint_states`` has a publisher and
``joint_commands`` a subscriber; detail: the law, N, and the counts.
"""

from __future__ import annotations

import argparse
import math
import struct
import sys

from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from drill_rig import interface
from drill_rig.cli import CommandParser
from drill_rig.params import (
    NodeParam,
    check_node_value,
    command_line_values,
    declare_own_parameters,
    parse_node_args,
)
from drill_rig.runner import error_exit, run_node
from drill_rig.transport import cdr
from drill_rig.transport.acks import wait_for_acks
from drill_rig.transport.status import StatusPublisher
from drill_sim.control.config import load_controller_config
from drill_sim.control.laws import controller_class, controller_names, make_controller
from drill_sim.model.inputs import InputError
from drill_sim.model.parameters import PARAMETER_NAMES, PARAMETERS, ParameterError

INPUT_QUEUE_DEPTH = 10_000   # samples: a controller descheduled for a while loses none
OUTPUT_QUEUE_DEPTH = 1_000   # answers kept for a plant that takes them in bursts
MATCH_CHECK_S = 0.1          # wall s between checks of the matched peers
CLOSE_ACK_TIMEOUT_S = 1.0    # on shutdown: longest wait until the plant has our answers


def _shipped_default() -> str:
    """The law config/controllers.yaml names (``controller:``), else the first one."""
    try:
        return load_controller_config().default
    except ParameterError:
        return controller_names()[0]


#: the law run unless another is asked for: the shipped file's choice
DEFAULT_LAW = _shipped_default()

CONTROLLER_PARAMETERS = (
    NodeParam("controller", DEFAULT_LAW, "control law (drill_sim.control.laws), one of "
              + "|".join(controller_names())),
    NodeParam("period", 0.001, "control period, s: answer every N = round(period * rate)-th "
              "sample", minimum=0.0, exclusive_minimum=True, maximum=10.0),
    NodeParam("rate", 1000.0, "sample rate of joint_states (the plant's rate), Hz",
              minimum=0.0, exclusive_minimum=True, maximum=20000.0),
    NodeParam("voltage_limit", float(PARAMETERS["voltage_limit"].default),
              "the amplifier's range, V: the law saturates its output at +- this "
              "(the plant's voltage_limit)", minimum=0.0, exclusive_minimum=True),
    NodeParam("stamp_epoch", 0.0, "subtracted from the stamps to give plant time, s (real "
              "time: the plant's stamp_epoch; simulated time: 0)"),
)
_ROWS = {row.name: row for row in CONTROLLER_PARAMETERS}


def tunable_name(law: str, tunable: str) -> str:
    """The ROS parameter of one tunable: ``<law>.<tunable>``."""
    return f"{law}.{tunable}"


def tunable_rows() -> dict[str, tuple[str, object]]:
    """``<law>.<tunable>`` -> (law name, its :class:`~drill_sim.control.laws.Tunable`)
    for every registered law."""
    return {tunable_name(law, row.name): (law, row)
            for law in controller_names() for row in controller_class(law).tunables}


def tunable_text(row) -> str:
    """What a tunable means, its unit and range (the parameter's description)."""
    if math.isinf(row.minimum) and math.isinf(row.maximum):
        return f"{row.doc}, {row.unit}"
    return f"{row.doc}, {row.unit}, in [{row.minimum:g}, {row.maximum:g}]"


class Controller(Node):
    """The controller node (see the module docstring); ``law`` is the running
    :class:`~drill_sim.control.laws.ControlLaw`, ``every`` its N."""

    def __init__(self, overrides: dict | None = None, node_name: str = "controller"):
        # undeclared names reach _on_set_parameters, which refuses them by name
        super().__init__(node_name, allow_undeclared_parameters=True)
        self.log = self.get_logger()
        self.tunables = tunable_rows()
        overrides = dict(overrides or {})
        self._declare_tunables(overrides)
        self.settings = declare_own_parameters(
            self, CONTROLLER_PARAMETERS, overrides, tuple(_ROWS) + tuple(self.tunables),
            "controller parameters", ignore=PARAMETER_NAMES)
        self.law = self._make_law(self.settings)
        self.n_answers = 0
        self.n_samples = 0
        self.n_resets = 0
        self._last = None                             # (ns, theta_u, theta_l) of the last sample
        self._in = cdr.template(interface.JOINT_STATES)
        self._out = cdr.template(interface.JOINT_COMMANDS)
        fields = self._out.dtype.fields
        self._out_buf = bytearray(self._out.bytes)
        self._out_offsets = (fields["sec"][1], fields["nanosec"][1], fields["effort"][1])
        self._pub = self.create_publisher(
            JointState, interface.JOINT_COMMANDS,
            interface.queue_qos(interface.JOINT_COMMANDS, OUTPUT_QUEUE_DEPTH))
        self._publish = self._pub.handle.publish_raw
        qos = interface.qos(interface.JOINT_STATES)
        qos.depth = INPUT_QUEUE_DEPTH
        self._sub = self.create_subscription(JointState, interface.JOINT_STATES,
                                             self.on_sample, qos, raw=True)
        self.create_subscription(Float64, interface.SPEED_SETPOINT, self._on_setpoint,
                                 interface.command_qos())
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.status = StatusPublisher(self, **self._detail())
        self._ready = False
        self.create_timer(MATCH_CHECK_S, self._report_matches,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.log.info(f"controller: {self.law.name} every {self.every} sample(s) "
                      f"({self.law.period:g} s at {self.settings['rate']:g} Hz), "
                      f"{self._tunables_text()}")

    def _declare_tunables(self, overrides: dict) -> None:
        """``<law>.<tunable>`` of every law, defaults from the law (or ``overrides``: the
        command line), values checked by the law's own rules (InputError naming them).
        Typed dynamically: ``-p pi_speed.setpoint:=5`` (an integer) is a set-point too."""
        from rcl_interfaces.msg import ParameterDescriptor

        for name, (law, row) in self.tunables.items():
            text = tunable_text(row)
            self.declare_parameter(name, float(overrides.get(name, row.default)),
                                   ParameterDescriptor(name=name, description=text,
                                                       dynamic_typing=True))
            row.check(self.get_parameter(name).value, law)

    # ------------------------------------------------------------------ the law
    def _make_law(self, settings: dict, pending: dict | None = None):
        """The law ``settings['controller']`` with its tunables from the parameters
        (and ``pending``: values being set, by tunable name)."""
        name = settings["controller"]
        values = {row.name: self.get_parameter(tunable_name(name, row.name)).value
                  for row in controller_class(name).tunables}
        values.update(pending or {})
        law = make_controller(name, settings["period"], settings["voltage_limit"], **values)
        self.every = max(1, round(settings["period"] * settings["rate"]))
        self._rate = float(settings["rate"])
        self._epoch_ns = round(settings["stamp_epoch"] * 1e9)
        return law

    def _tunables_text(self) -> str:
        return ", ".join(f"{k} = {v:g}" for k, v in self.law.values().items())

    def _detail(self) -> dict:
        return {"controller": self.law.name, "every": self.every,
                "samples": self.n_samples, "answers": self.n_answers}

    def reset_law(self, why: str) -> None:
        self.law.reset()
        self.n_resets += 1
        self.log.info(f"controller: {self.law.name} reset ({why})")

    # ------------------------------------------------------------------ samples
    def on_sample(self, data: bytes) -> None:
        """One serialized joint_states sample: answer it if k % N == 0."""
        fixed = self._in.decode_fixed(data)
        if fixed is not None:                  # the plant's layout: angles, then efforts
            sec, nanosec, theta_u, theta_l = fixed[:4]
        else:
            try:
                head, names, position, _, _ = cdr.decode_joint_state(data)
                names = list(names)
                theta_u, theta_l = (position[names.index(j)] for j in interface.JOINTS)
            except (cdr.CdrError, UnicodeDecodeError, ValueError, IndexError) as exc:
                self.log.warning(f"joint_states sample without the encoder angles of "
                                 f"{list(interface.JOINTS)} skipped ({exc})",
                                 throttle_duration_sec=5.0)
                return
            sec, nanosec = head.sec, head.nanosec
        self.n_samples += 1
        ns = sec * 1_000_000_000 + nanosec - self._epoch_ns
        last = self._last
        if last is not None:
            if ns <= last[0]:
                self.reset_law(f"the stamps went back from {last[0] * 1e-9:.6f} s to "
                               f"{ns * 1e-9:.6f} s: the plant restarted")
            elif theta_u == 0.0 and theta_l == 0.0 and (last[1] != 0.0 or last[2] != 0.0):
                self.reset_law(f"the rig is back at rest at {ns * 1e-9:.6f} s: the plant "
                               "was reset")
        self._last = (ns, theta_u, theta_l)
        k = round(ns * self._rate * 1e-9)
        if k % self.every:
            return
        u = self.law.step(ns * 1e-9, theta_u, theta_l)
        buf = self._out_buf
        o_sec, o_nsec, o_eff = self._out_offsets
        struct.pack_into("<i", buf, o_sec, sec)
        struct.pack_into("<I", buf, o_nsec, nanosec)
        struct.pack_into("<d", buf, o_eff, u)
        self._publish(bytes(buf))
        self.n_answers += 1

    def _report_matches(self) -> None:
        peers = (self._sub.handle.get_publisher_count(), self._pub.get_subscription_count())
        ready = all(peers)
        if ready != self._ready:
            self._ready = ready
            self.log.info(f"controller: joint_states from {peers[0]} publisher(s), "
                          f"joint_commands to {peers[1]} subscriber(s)")
        if self.status.state != "stopping":
            self.status.set("ready" if ready or self.status.state == "ready" else "starting",
                            **self._detail())

    # ------------------------------------------------------------------ inputs
    def _on_setpoint(self, msg) -> None:
        name = tunable_name(self.law.name, "setpoint")
        if name not in self.tunables:
            self.log.warning(f"speed_setpoint = {msg.data!r} ignored: {self.law.name} has no "
                             "set-point", throttle_duration_sec=5.0)
            return
        result = self.set_parameters([Parameter(name, value=float(msg.data))])[0]
        if not result.successful:
            self.log.warning(f"speed_setpoint refused: {result.reason}")

    def _on_reset(self, request, response):
        self.reset_law("on request")
        response.success, response.message = True, f"{self.law.name} reset"
        return response

    # ------------------------------------------------------------------ parameters
    def _on_set_parameters(self, parameters) -> SetParametersResult:
        own = dict(self.settings)
        tunables: dict[str, dict[str, float]] = {}
        try:
            for p in parameters:
                if p.name == "use_sim_time":
                    continue
                if p.name in _ROWS:
                    own[p.name] = check_node_value(_ROWS[p.name], p.value, "set_parameters")
                elif p.name in self.tunables:
                    law, row = self.tunables[p.name]
                    tunables.setdefault(law, {})[row.name] = row.check(p.value, law)
                else:
                    raise ParameterError(f"set_parameters: unknown parameter {p.name!r} = "
                                         f"{p.value!r} (known: controller, period, rate, "
                                         f"voltage_limit, stamp_epoch, <law>.<tunable>: "
                                         f"{', '.join(self.tunables)})")
            if own["controller"] not in controller_names():
                controller_class(own["controller"])          # InputError naming it
        except (ParameterError, InputError) as exc:
            self.log.warning(f"rejected: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        if not hasattr(self, "law"):                          # during __init__
            return SetParametersResult(successful=True)
        if any(own[k] != self.settings[k] for k in _ROWS):
            try:
                law = self._make_law(own, tunables.get(own["controller"]))
            except InputError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            self.settings, self.law = own, law
            self.log.info(f"controller: {law.name} every {self.every} sample(s), "
                          f"{self._tunables_text()} (from its reset state)")
        elif self.law.name in tunables:
            self.law.set(**tunables[self.law.name])
            self.log.info(f"controller: {self._tunables_text()}")
        return SetParametersResult(successful=True)

    def close(self) -> None:
        """On shutdown: say so, and give the plant our last answers."""
        try:
            self.status.set("stopping", **self._detail())
            wait_for_acks((self._pub,), CLOSE_ACK_TIMEOUT_S)
        except Exception:  # noqa: BLE001 - shutting down
            pass


# ---------------------------------------------------------------------- command line
def _parameter_lines() -> str:
    rows = [(r.name, r.default, r.description) for r in CONTROLLER_PARAMETERS]
    rows += [(name, row.default, tunable_text(row))
             for name, (_, row) in tunable_rows().items()]
    return "\n".join(f"  {name} (default {default!r}): {text}" for name, default, text in rows)


def parser() -> argparse.ArgumentParser:
    p = CommandParser(
        prog="drill-rig controller", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="A control law of drill_sim.control over topics: joint_states (encoder "
                    "angles) in, joint_commands (voltage, stamped with the sample it "
                    "answers) out, every N = period * rate samples.",
        epilog="ROS parameters (-p NAME:=VALUE after --ros-args, --params-file "
               "config/controllers.yaml, ros2 param set /controller NAME VALUE at run "
               "time):\n" + _parameter_lines())
    p.add_argument("--controller", help=f"control law: {', '.join(controller_names())} "
                   f"(default {DEFAULT_LAW})")
    p.add_argument("--period", type=float, help="control period, s (default 0.001)")
    p.add_argument("--rate", type=float, help="the plant's sample rate, Hz (default 1000)")
    p.add_argument("--setpoint", type=float, help="speed set-point of the law, rad/s")
    return p


def main(argv=None) -> int:
    args, ros_args = parse_node_args(parser(), argv)
    try:
        overrides = command_line_values(args, _ROWS, ("controller", "period", "rate"))
        law = overrides.get("controller", DEFAULT_LAW)
        controller_class(law)
        if args.setpoint is not None:
            overrides[tunable_name(law, "setpoint")] = float(args.setpoint)
    except (ParameterError, InputError) as exc:
        return error_exit(exc)
    # the options win over a parameter file (config/controllers.yaml names a default law):
    # in ROS the last assignment of a name wins, so they go last, as -p
    extra = [item for name, value in overrides.items()
             for item in ("-p", f"{name}:={value!r}" if isinstance(value, float)
                          else f"{name}:={value}")]
    if extra:
        ros_args = (ros_args or ["--ros-args"]) + extra
    return run_node(lambda: Controller(overrides), "drill_rig_controller", ros_args,
                    executor="events")


__all__ = ["CONTROLLER_PARAMETERS", "Controller", "main", "parser", "tunable_name",
           "tunable_rows"]


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
