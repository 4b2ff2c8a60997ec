"""The demo's closed loop (``./scripts/demo``): open loop against a controller, on the node suite.

Two plants of one configuration run at once in simulated time, in namespaces ``/open``
and ``/closed``, from rest:

* ``/open`` at the constant voltage that holds the set-point speed in steady rotation
  (``drill_sim.equilibria.branches.voltage_of_speed``; 2.9 V for 5 rad/s on the
  torsional rig): below fold E that equilibrium is not reached from rest, the rig
  sticks and slips;
* ``/closed`` with a ``controller`` node (the law ``--law``, gains from
  config/controllers.yaml) lock-step with its plant: the law brings the lower disc to
  the set-point and keeps it there.

The lower-disc speed (``joint_states_true``, the simulator's exact state) and the
voltage of both are plotted side by side (``closed_loop.png``); the last ``window``
seconds of each are classed (:func:`drill_sim.measure.steady_state.classify`) and the
closed loop is called suppressed when the lower disc never sticks there and stays
within 2 % of the set-point (as :meth:`drill_sim.control.closed_loop.ClosedLoopRun.assess`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drill_rig import interface as itf

READY_S = 90.0
STUCK_SPEED = 0.01     # rad/s: the lower disc sticks below this (exact state)
BAND = 0.02            # of the set-point


@dataclass
class LoopTrace:
    """One plant's run: t (s), omega_l (rad/s), the voltage at t (V)."""

    ns: str
    t: np.ndarray
    omega_l: np.ndarray
    voltage: np.ndarray

    def verdict(self, setpoint: float, window: float) -> dict:
        from drill_sim.measure.steady_state import classify

        m = self.t >= self.t[-1] - window
        w = self.omega_l[m]
        stuck = w < STUCK_SPEED
        sticks = int(np.count_nonzero(stuck[1:] & ~stuck[:-1]) + bool(stuck[0]))
        inside = bool(np.all(np.abs(w - setpoint) <= BAND * setpoint))
        return {"class": classify(self.t[m], w).cls, "min": float(w.min()),
                "max": float(w.max()), "mean": float(w.mean()), "sticks": sticks,
                "suppressed": inside and sticks == 0,
                "mean_voltage": float(np.mean(self.voltage[m]))}


class _Probe:
    """Our node: each plant's exact state, the closed loop's answers, the open loop's
    voltage."""

    def __init__(self, domain: int | None):
        import rclpy
        from rclpy.context import Context
        from rclpy.experimental import EventsExecutor

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("demo_loop", context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.boxes: dict[str, list[bytes]] = {}

    def keep(self, topic: str, msg_class) -> None:
        qos = itf.sensor_qos()
        qos.depth = 100_000
        box = self.boxes.setdefault(topic, [])
        self.node.create_subscription(msg_class, topic, box.append, qos, raw=True)

    def spin_until(self, done, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if done():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return done()

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def _stamp(data: bytes) -> float:
    from drill_rig.transport.cdr import read_stamp

    sec, nanosec = read_stamp(data)
    return sec + nanosec * 1e-9


def _true_speed(datas: list[bytes]) -> tuple[np.ndarray, np.ndarray]:
    from drill_rig.transport import cdr

    rows = cdr.template(itf.TRUE_STATE).decode_block(datas)
    t = rows["sec"] + rows["nanosec"] * 1e-9
    return t, rows["velocity"][:, 1]


def _answers(datas: list[bytes]) -> tuple[np.ndarray, np.ndarray]:
    from drill_rig.transport import cdr

    out = [(h.seconds, eff[0]) for h, _, _, _, eff in map(cdr.decode_joint_state, datas)]
    arr = np.array(out) if out else np.zeros((0, 2))
    return arr[:, 0], arr[:, 1]


def run_loop_demo(config: str, law: str, setpoint: float, duration: float, rate: float,
                  log, domain: int | None = None, controller_params=()) -> dict:
    """Run the open and the closed loop for ``duration`` s of plant time; the traces and
    wall time (see the module docstring)."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from drill_rig.experiment_cli import controller_node_args
    from drill_rig.processes import ProcessGroup, rig_remaps
    from drill_sim.equilibria.branches import voltage_of_speed
    from drill_sim.model.parameters import load_parameters

    params = load_parameters(config)
    u_open = float(voltage_of_speed(params, setpoint))
    log(f"closed loop: {config}, {law} to {setpoint:g} rad/s beside the open loop at "
        f"{u_open:.3f} V (its steady-rotation voltage), {duration:g} s at {rate:g} Hz")
    probe = _Probe(domain)
    t0 = time.monotonic()
    n_ticks = int(round(duration * rate))
    try:
        with ProcessGroup(domain_id=domain) as group:
            probe.keep(f"/closed/{itf.TRUE_STATE}", JointState)
            probe.keep(f"/closed/{itf.JOINT_COMMANDS}", JointState)
            volt = probe.node.create_publisher(Float64, f"/open/{itf.MOTOR_VOLTAGE}",
                                               itf.command_qos())
            c_args, c_ros = controller_node_args(law, 1.0 / rate, rate, controller_params)
            c_args += ["--setpoint", repr(setpoint)]
            # each rig its own /clock and /diagnostics
            group.start("controller", c_args, namespace="/closed",
                        ros_args=["-p", "use_sim_time:=true", *rig_remaps("closed"), *c_ros]
                        ).wait_ready(READY_S)
            common = ["--config", config, "--sim-time", "--rate", repr(rate)]
            truth = ["-p", "publish_true_state:=true", "-p", "command_timeout:=0.0",
                     "-p", "pace_topic:=''"]
            gate = f"wait_for_subscribers:={itf.JOINT_STATES}:1,{itf.TRUE_STATE}:1"
            group.start("plant", common, namespace="/closed", ros_args=[
                *rig_remaps("closed"), *truth, "-p", "lockstep:=true", "-p", gate])
            # the open loop's clock starts once we take its state, after its voltage is sent
            group.start("plant", common, namespace="/open", ros_args=rig_remaps("open") + truth + [
                "-p", f"wait_for_subscribers:={itf.TRUE_STATE}:1"])
            if not probe.spin_until(lambda: volt.get_subscription_count() > 0, READY_S):
                raise RuntimeError("the open-loop plant did not subscribe to motor_voltage")
            volt.publish(Float64(data=u_open))
            probe.keep(f"/open/{itf.TRUE_STATE}", JointState)
            for proc in group.processes:
                proc.wait_ready(READY_S)
            done = lambda: all(len(probe.boxes[f"{ns}/{itf.TRUE_STATE}"]) >= n_ticks  # noqa: E731
                               for ns in ("/open", "/closed"))
            if not probe.spin_until(done, 20 * duration + 60):
                raise RuntimeError("the plants did not reach "
                                   f"{duration:g} s of plant time in time")
            group.stop_all()
        wall = time.monotonic() - t0
        traces = {}
        for ns in ("/open", "/closed"):
            t, w = _true_speed(probe.boxes[f"{ns}/{itf.TRUE_STATE}"][:n_ticks])
            if ns == "/open":
                u = np.full(t.shape, u_open)
            else:
                ta, ua = _answers(probe.boxes[f"/closed/{itf.JOINT_COMMANDS}"])
                i = np.searchsorted(ta, t - 0.5 / rate, side="right") - 1   # answer before t
                u = np.where(i >= 0, ua[np.clip(i, 0, None)], 0.0) if ta.size else t * 0
            traces[ns] = LoopTrace(ns, t, w, u)
    finally:
        probe.close()
    return {"traces": traces, "u_open": u_open, "wall": wall, "setpoint": setpoint,
            "law": law, "duration": duration, "config": config}


def plot_loops(res: dict, path: Path, window: float) -> None:
    """omega_l and the voltage of the open and the closed loop, side by side."""
    from drill_sim.io.plotting import _pyplot

    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True, sharey="row")
    for col, ns in enumerate(("/open", "/closed")):
        tr = res["traces"][ns]
        v = tr.verdict(res["setpoint"], window)
        what = (f"open loop at {res['u_open']:.3f} V" if ns == "/open" else
                f"closed loop: {res['law']} to {res['setpoint']:g} rad/s")
        state = "suppressed" if v["suppressed"] else "stick-slip"
        axes[0, col].plot(tr.t, tr.omega_l, lw=0.8)
        axes[0, col].axhline(res["setpoint"], color="0.5", ls="--", lw=0.8)
        axes[0, col].set_title(f"{what}\nlast {window:g} s: {v['class']}, {state}, "
                               f"omega_l {v['min']:.2f}..{v['max']:.2f} rad/s", fontsize=9)
        axes[1, col].plot(tr.t, tr.voltage, lw=0.8, color="tab:red")
        axes[1, col].set_xlabel("t [s]")
        for ax in axes[:, col]:
            ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("ω_l [rad/s]")
    axes[1, 0].set_ylabel("u [V]")
    fig.suptitle(f"{res['config']}: stick-slip open loop, suppressed by the controller "
                 "(node suite, simulated time)", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def summary_lines(res: dict, window: float) -> list[str]:
    lines = [f"== closed loop ({res['config']}): {res['duration']:g} s simulated per plant "
             f"in {res['wall']:.0f} s wall"]
    for ns in ("/open", "/closed"):
        v = res["traces"][ns].verdict(res["setpoint"], window)
        what = (f"open loop, {res['u_open']:.3f} V" if ns == "/open" else
                f"{res['law']}, set-point {res['setpoint']:g} rad/s")
        lines.append(f"   {what:32s} last {window:g} s: {v['class']:12s} omega_l "
                     f"{v['min']:7.3f}..{v['max']:7.3f} rad/s, mean {v['mean']:.3f}, "
                     f"{v['sticks']} stick phase(s), mean voltage {v['mean_voltage']:.3f} V: "
                     + ("suppressed" if v["suppressed"] else "stick-slip"))
    return lines


__all__ = ["LoopTrace", "plot_loops", "run_loop_demo", "summary_lines"]
