"""Run one node in its own process: rclpy init, spin, clean stop on SIGINT/SIGTERM.

``run_node(make, name, ros_args)`` is the ``main`` body every drill_rig node shares: it
initialises rclpy with the ``--ros-args`` part of the command line (without rclpy's own
signal handlers), builds the node with ``make()``, spins until SIGINT or SIGTERM, and
returns the exit code: 0 after a clean stop, 2 with a one-line ``drill-rig: error: ...``
for bad parameters. ``make()`` returns an rclpy ``Node`` (a subclass in the style of the
rclpy minimal examples), or an object holding one as ``.node``. Optional hooks of it:

* ``work() -> bool``: called between spins (a node that polls raw readers); True when it
  found work, so the executor is spun without waiting;
* ``done``: a true attribute ends the spin (a node that failed or finished);
* ``finish(spin_once, abort)``: after a stop signal, before ``close``: the node may go
  on spinning (``spin_once(timeout_s)``) to finish what is under way, until ``abort()``
  (a second signal);
* ``close()``: called before the node is destroyed (to say it is stopping, to wait for
  the subscribers, to close a bag);
* ``exit_code``: the process's exit code after a stop (default 0).
"""

from __future__ import annotations

import gc
import signal
import sys
from collections.abc import Callable

from drill_sim.model.inputs import InputError
from drill_sim.model.parameters import ParameterError

SPIN_TIMEOUT_S = 0.1   # the stop flag is checked at least this often


def error_exit(message: object) -> int:
    """Print the one-line ``drill-rig: error: <message>`` to stderr; the exit code, 2."""
    print(f"drill-rig: error: {message}", file=sys.stderr)
    return 2


def check_params_files(ros_args: list[str]) -> str | None:
    """The one-line problem of the first ``--params-file FILE`` of ``ros_args`` that rcl
    would refuse with a traceback (missing, a folder, not UTF-8, malformed YAML, not a
    mapping of node sections); None when all look readable."""
    import yaml

    files = [ros_args[i + 1] for i, a in enumerate(ros_args[:-1]) if a == "--params-file"]
    if ros_args and ros_args[-1] == "--params-file":
        return "--params-file: expected a file name after it"
    for path in files:
        where = f"--params-file {path!r}"
        try:
            with open(path, "rb") as fh:
                raw = fh.read()
        except IsADirectoryError:
            return f"{where}: is a directory, expected a YAML file"
        except OSError as exc:
            return f"{where}: {exc.strerror}"
        try:
            doc = yaml.safe_load(raw.decode("utf-8"))
        except UnicodeDecodeError as exc:
            return f"{where}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at {exc.start})"
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
            problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
            return f"{where}: malformed YAML{at}: {problem}"
        if not isinstance(doc, dict) or not all(
                isinstance(v, dict) and isinstance(v.get("ros__parameters"), dict)
                for v in doc.values()):
            return (f"{where}: expected '<node or /**>: ros__parameters: {{...}}' sections "
                    "(the ROS 2 parameter-file layout)")
    return None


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

    problem = check_params_files(list(ros_args))
    if problem is not None:
        for s, handler in previous.items():
            signal.signal(s, handler)
        return error_exit(problem)
    try:
        rclpy.init(args=[name] + list(ros_args),
                   signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - rcl's RCLError: one line, not a traceback
        for s, handler in previous.items():
            signal.signal(s, handler)
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        return error_exit(f"--ros-args {' '.join(ros_args[1:])!r}: {first}")
    wrapper = node = None
    code = 0
    try:
        wrapper = make()
        node = wrapper if isinstance(wrapper, Node) else wrapper.node
        if executor == "events":
            from rclpy.experimental import EventsExecutor
            ex = EventsExecutor()
        else:
            ex = SingleThreadedExecutor()
        ex.add_node(node)
        # what start-up built (modules, numba, rclpy: some 10^5 objects) lives as long as
        # the process: out of the collector's sight, or each full collection stalls the
        # node some 60 ms (ticks computed late, answers superseded)
        gc.collect()
        gc.freeze()
        work = getattr(wrapper, "work", None)
        idle = getattr(wrapper, "idle_wait", SPIN_TIMEOUT_S)
        try:
            while not stop and rclpy.ok() and not getattr(wrapper, "done", False):
                busy = work() if work is not None else False
                ex.spin_once(timeout_sec=0.0 if busy else idle)
            finish = getattr(wrapper, "finish", None)
            if finish is not None:
                finish(lambda timeout: ex.spin_once(timeout_sec=timeout),
                       lambda: len(stop) > 1)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
    except (ParameterError, InputError, ParameterException) as exc:
        code = error_exit(exc)
    finally:
        if node is not None:
            close = getattr(wrapper, "close", None)
            if close is not None:
                close()
            code = code or int(getattr(wrapper, "exit_code", 0))
            try:
                node.destroy_node()
            except Exception:  # noqa: BLE001 - shutting down anyway
                pass
        if rclpy.ok():
            rclpy.shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return code


__all__ = ["run_node", "error_exit"]
