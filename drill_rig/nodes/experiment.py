"""The experiment node: bifurcation sweeps (sections 4.3.1, 5.3.1) on running plants.

``ExperimentNode`` drives one or more plants, each in its own namespace, through the
steps of a :class:`drill_sim.experiment.sweep.SweepPlan`. The steps, windows, perturbations,
step classification and start/stall checks are
:class:`drill_sim.experiment.controller.SweepController`, one per plant; this node wires
each to its plant's topics: it passes in the filtered omega_l
(``<ns>/joint_states_filtered``, lower disc velocity) and r (``<ns>/lateral_filtered``)
with their header stamps (the plant's time), and publishes what comes out: the voltage on
``<ns>/motor_voltage`` (or, with ``quantity:=setpoint``, the speed set-point on
``<ns>/speed_setpoint`` of the controller node beside the plant), hold/kick
perturbations, the progress stamp the plant paces on (``<ns>/experiment_progress``)
and the step events on ``<ns>/experiment_event``
(std_msgs/String, one JSON object per event: ``{"event": "step_start"|"record_start"|
"step_end"|"lead_in"|"done"|"error", "namespace", "step", "voltage", "direction", "t",
...}``; ``step_end`` carries the CSV row), so a bag of the run can be cut into steps.

Status (``~/status``, :mod:`drill_rig.transport.status`): "starting", "ready" once every
plant's commands are matched and its run has begun, "stopping" when the experiment is
over (done or failed); then the node shuts its context down, which ends the spin of
:func:`drill_rig.runner.run_node`.

``drill-rig experiment`` and ``ros2 run drill_rig experiment`` (:func:`main`) are
:mod:`drill_rig.experiment_cli`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.utilities import get_default_context, try_shutdown
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

from drill_rig import interface as itf
from drill_rig.params import unknown_overrides
from drill_rig.transport.acks import wait_for_acks
from drill_rig.transport.status import StatusPublisher, StatusWatcher
from drill_sim.experiment.controller import (
    PARAMETERS,
    RESEND_WALL,
    Actions,
    SweepController,
    check_config,
    make_plans,
    swept,
)
from drill_sim.experiment.sweep import StepResult, SweepError, SweepPlan
from drill_sim.model.inputs import VoltageSchedule

#: the node's parameters: name -> (default, description)
NODE_PARAMETERS = PARAMETERS
WATCHDOG_S = 0.5       # wall s between the start/stall checks
FINISH_CHECK_S = 0.1   # wall s between checks whether the experiment is over
FLUSH_TIMEOUT_S = 5.0  # wall s to wait for the last commands and events to be acknowledged


class ExperimentError(RuntimeError):
    """The experiment cannot go on (a plant stopped, bad parameters); names the plant."""


def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


class PlantLink:
    """One plant's topics wired to its :class:`SweepController` (``self.ctl``)."""

    def __init__(self, node: ExperimentNode, plan: SweepPlan,
                 schedule: VoltageSchedule | None):
        self.node, self.ns = node, plan.namespace
        qos_c, qos_s = itf.command_qos(), itf.sensor_qos()
        name = lambda topic: f"{self.ns.rstrip('/')}/{topic}"  # noqa: E731
        self.pubs = {topic: node.create_publisher(Float64, name(topic), qos_c)
                     for topic in (itf.MOTOR_VOLTAGE, itf.HOLD_LOWER, itf.KICK_LOWER)}
        quantity = swept(node.p["quantity"])
        if quantity.topic not in self.pubs:      # a set-point to the controller node
            self.pubs[quantity.topic] = node.create_publisher(Float64, name(quantity.topic),
                                                              qos_c)
        self.pub_event = node.create_publisher(String, name(itf.EXPERIMENT_EVENT),
                                               itf.event_qos())
        # the plant (unpaced sim time) stays within max_ahead of what we have processed
        self.pub_progress = node.create_publisher(JointState, name(itf.EXPERIMENT_PROGRESS),
                                                  qos_s)
        self._progress = JointState()
        if node.p["signal"] == "true":
            self.topic = name(itf.TRUE_STATE)
            node.create_subscription(JointState, self.topic, self._on_true, qos_s)
        else:
            self.topic = name(itf.JOINT_STATES_FILTERED)
            node.create_subscription(JointState, self.topic, self._on_joints, qos_s)
            node.create_subscription(itf.topic_class(itf.LATERAL_FILTERED),
                                     name(itf.LATERAL_FILTERED), self._on_lateral, qos_s)
        self.ctl = SweepController(plan, schedule,
                                   command_subscribers=node.p["command_subscribers"],
                                   links=self._links, thresholds=node.thresholds,
                                   topic=self.topic, quantity=quantity.name)

    def _links(self) -> tuple[int, int]:
        progress = self.pub_progress.get_subscription_count() if self.pub_progress else 0
        return self.pubs[self.ctl.swept.topic].get_subscription_count(), progress

    # ---------------------------------------------------------------- messages in
    def _on_joints(self, msg) -> None:
        """omega_l (the lower disc's velocity) at the message's stamp."""
        if self.ctl.done:
            return
        t = _stamp(msg)
        try:
            w = float(msg.velocity[list(msg.name).index(itf.JOINTS[1])])
        except (ValueError, IndexError):
            return self._bad(f"{self.topic}: message without a velocity for "
                             f"{itf.JOINTS[1]!r} (names {list(msg.name)}, "
                             f"{len(msg.velocity)} velocities) skipped")
        if not math.isfinite(w) or not math.isfinite(t):
            return self._bad(f"{self.topic}: non-finite sample omega_l = {w!r} at t = {t!r} s "
                             f"skipped")
        self.apply(self.ctl.on_speed(t, w), msg.header.stamp)

    def _on_true(self, msg) -> None:
        """joint_states_true: omega_l, and r = hypot(x, y) of the lateral joints."""
        names = list(msg.name)
        if itf.LATERAL_JOINTS[0] in names:
            ix, iy = (names.index(j) for j in itf.LATERAL_JOINTS)
            if len(msg.position) > max(ix, iy):
                self.ctl.on_radius(_stamp(msg), math.hypot(msg.position[ix],
                                                           msg.position[iy]))
        self._on_joints(msg)

    def _on_lateral(self, msg) -> None:
        """lateral_filtered: r, the radial displacement, in vector.z."""
        self.ctl.on_radius(_stamp(msg), float(msg.vector.z))

    def _bad(self, text: str) -> None:
        warning = self.ctl.bad(text)
        if warning:
            self.node.get_logger().warning(warning)

    # ---------------------------------------------------------------- actions out
    def apply(self, actions: Actions, stamp=None) -> None:
        """Publish what the controller asked for; an error fails the experiment."""
        for topic, value in actions.commands:
            self.pubs[topic].publish(Float64(data=value))
        for payload in actions.events:
            self.publish_event(payload)
        for line in actions.log:
            self.node.get_logger().info(line)
        if actions.progress and stamp is not None and self.pub_progress is not None:
            self._progress.header.stamp = stamp
            self.pub_progress.publish(self._progress)
        if self.ctl.done and self.pub_progress is not None:
            self.node.destroy_publisher(self.pub_progress)   # the plant no longer paces on us
            self.pub_progress = None
        if actions.error:
            self.node.fail(actions.error)
        self.node.update_status()

    def publish_event(self, payload: dict) -> None:
        self.pub_event.publish(String(data=json.dumps(payload, allow_nan=True)))

    def flush(self) -> None:
        """Wait (bounded) until the subscribers (plant, recorder) acknowledged the last
        commands and events: a sample still in flight when its writer goes away is lost."""
        wait_for_acks((self.pubs[self.ctl.swept.topic], self.pub_event), FLUSH_TIMEOUT_S)


class ExperimentNode(Node):
    """The experiment (see the module docstring). Parameters: NODE_PARAMETERS, read once
    at start; later changes are refused with a reason. ``alive()``: an optional check of
    the child processes, an error text when one died; ``progress(node)``: called with
    every watchdog round."""

    def __init__(self, alive: Callable[[], str | None] | None = None,
                 progress: Callable[[ExperimentNode], None] | None = None, **kwargs):
        super().__init__("experiment", **kwargs)
        self.p = self._declare_parameters()
        checked = check_config(self.p)
        self.plans = make_plans(self.p, checked)
        self.thresholds: dict = {}
        self.error: str | None = None
        self.alive, self.progress = alive, progress
        self.runs = [PlantLink(self, plan, checked["schedule"]) for plan in self.plans]
        self.filters = None
        if self.p["signal"] == "filtered":    # for the messages of a plant that never comes
            self.filters = StatusWatcher(self, [self._filter(run.ns) for run in self.runs])
        self.add_on_set_parameters_callback(self._refuse)
        self.status = StatusPublisher(self, namespaces=[run.ns for run in self.runs])
        self._steady_timer(RESEND_WALL / 2, self.heartbeat)
        self._steady_timer(WATCHDOG_S, self.watchdog)
        self._finish_timer = self._steady_timer(FINISH_CHECK_S, self._finish_if_over)

    def _declare_parameters(self) -> dict:
        for name, (default, desc) in NODE_PARAMETERS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=desc))
        unknown = unknown_overrides(self, tuple(NODE_PARAMETERS))
        if unknown:
            raise SweepError(f"unknown parameter(s) {unknown}: known are "
                             f"{sorted(NODE_PARAMETERS)}")
        return {n: self.get_parameter(n).value for n in NODE_PARAMETERS}

    def _steady_timer(self, period: float, callback):
        return self.create_timer(period, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))

    @staticmethod
    def _filter(ns: str) -> str:
        return f"{ns.rstrip('/')}/filter"

    def _refuse(self, params):
        names = [p.name for p in params]
        return SetParametersResult(
            successful=False,
            reason=f"{names}: the experiment reads its parameters once at start; "
                   f"start a new experiment to change them")

    # ---------------------------------------------------------------- callbacks
    def heartbeat(self) -> None:
        for run in self.runs:
            run.apply(run.ctl.heartbeat())

    def watchdog(self) -> None:
        for run in self.runs:
            msg = run.ctl.check(self.p["start_timeout"], self.p["stall_timeout"])
            if msg:
                if run.ctl.n_msgs == 0 and self.filters is not None:
                    state = self.filters.state(self._filter(run.ns))
                    msg += f"; {self._filter(run.ns)} status: {state or 'none seen'}"
                self.fail(msg)
                return
        if self.alive is not None and self.error is None:
            dead = self.alive()
            if dead:
                self.fail(dead)
        if self.progress is not None:
            self.progress(self)

    def _finish_if_over(self) -> None:
        """Once done or failed: "stopping", the last commands and events delivered, and
        the context shut down (which ends the spin)."""
        if not self.finished:
            return
        self.destroy_timer(self._finish_timer)
        self.status.set("stopping", error=self.error)
        for run in self.runs:
            run.flush()
        # through rclpy: a shut-down default context is replaced, for a next rclpy.init
        try_shutdown(context=None if self.context is get_default_context() else self.context)

    # ---------------------------------------------------------------- state
    def update_status(self) -> None:
        if self.status.state == "starting" and all(r.ctl.phase != "wait" for r in self.runs):
            self.status.set("ready", namespaces=[run.ns for run in self.runs])

    def fail(self, message: str) -> None:
        if self.error is None:
            self.error = message
            self.get_logger().error(message)
            for run in self.runs:
                payload = run.ctl.error_event(message)
                if payload is not None:
                    run.publish_event(payload)

    @property
    def finished(self) -> bool:
        return self.error is not None or all(r.ctl.done for r in self.runs)

    @property
    def results(self) -> list[StepResult]:
        rows = [res for run in self.runs for res in run.ctl.results]
        return sorted(rows, key=lambda r: r.step)

    def close(self) -> None:
        """On an interrupted run: "stopping" (a finished one said so already)."""
        if self.context.ok():
            self.status.set("stopping", error=self.error)


def main(argv=None) -> int:
    """``drill-rig experiment`` / ``ros2 run drill_rig experiment``
    (:func:`drill_rig.experiment_cli.main`)."""
    from drill_rig.experiment_cli import main as cli_main

    return cli_main(argv)


__all__ = ["NODE_PARAMETERS", "ExperimentError", "ExperimentNode", "PlantLink", "main"]
