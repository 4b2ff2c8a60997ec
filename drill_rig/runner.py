"""Run one node in its own process: rclpy init, spin, clean stop on SIGINT/SIGTERM.

``run_node(make, name, ros_args)`` is the ``main`` body every drill_rig node shares: it
initialises rclpy with the ``--ros-args`` part of the command line (without rclpy's own
signal handlers), builds the node with ``make()``, spins until SIGINT or SIGTERM, and
returns the exit code: 0 after a clean stop, 2 with a one-line ``drill-rig: error: ...``
for bad parameters. ``make()`` returns an rclpy ``Node`` (a subclass in the style of the
rclpy minimal examples), or an object holding one as ``.node``; either may have a
``close()``, called before the node is destroyed (to say it is stopping, to wait for
the subscribers, to close a bag).
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable

from drill_sim.model.inputs import InputError
from drill_sim.model.parameters import ParameterError

SPIN_TIMEOUT_S = 0.1   # the stop flag is checked at least this often


def run_node(make: Callable[[], object], name: str, ros_args: list[str],
             executor: str = "single") -> int:
    """Build the node with ``make()`` and spin it until SIGINT/SIGTERM; the exit code.

    ``executor``: "single" (rclpy's SingleThreadedExecutor) or "events"
    (rclpy.experimental.EventsExecutor, for high-rate subscribers: it dispatches a
    callback with far less Python per message).
    """
    stop = []

    def on_signal(signum, frame):
        stop.append(signum)

    # first of all: a signal during the (slow) rclpy import stops the node cleanly too
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=[name] + list(ros_args), signal_handler_options=SignalHandlerOptions.NO)
    wrapper = node = None
    try:
        wrapper = make()
        node = wrapper if isinstance(wrapper, Node) else wrapper.node
        if executor == "events":
            from rclpy.experimental import EventsExecutor
            ex = EventsExecutor()
        else:
            ex = SingleThreadedExecutor()
        ex.add_node(node)
        try:
            while not stop and rclpy.ok():
                ex.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        return 0
    except (ParameterError, InputError, ParameterException) as exc:
        print(f"drill-rig: error: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            close = getattr(wrapper, "close", None)
            if close is not None:
                close()
            try:
                node.destroy_node()
            except Exception:  # noqa: BLE001 - shutting down anyway
                pass
        if rclpy.ok():
            rclpy.shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)


__all__ = ["run_node"]
