"""Start drill_rig nodes as child processes and stop them by PID.

Used by ``drill-rig up``, the experiment CLI and the integration tests: every node runs
in its own process (talking over DDS), in its own process group, with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and the caller's (or a given) ROS_DOMAIN_ID.

    from drill_rig.processes import ProcessGroup, start_node

    with ProcessGroup(domain_id=43) as group:
        plant = group.start("plant", ["--config", "torsional", "--sim-time"])
        filt = group.start("filter", namespace="/rig2")
        plant.wait_ready(timeout=20)          # it published its status
        ...
    # leaving the block stops them in reverse start order: SIGINT, SIGTERM, SIGKILL

API:

* ``start_node(name, args=(), env=None, namespace=None, domain_id=None, ros_args=(),
  ready=None, echo=None) -> NodeProcess``: ``sys.executable -m drill_rig.cli NAME ARGS
  [--ros-args -r __ns:=NAMESPACE ROS_ARGS]``. Output (stdout and stderr) is read by a
  thread: kept (last lines, :meth:`NodeProcess.output`) and, with ``echo`` a stream,
  copied there prefixed with ``[name]``.
* ``NodeProcess``: ``.pid``, ``.alive()``, ``.returncode``, ``.wait_ready(timeout)`` (the
  node's first status on its latched ``~/status`` topic, see
  :mod:`drill_rig.transport.status`; or a line matching ``ready=``, a regex given to
  start_node, for a program that publishes no status), ``.wait_status(state, timeout,
  accept=None)`` (a given state, optionally with a test on the status),
  ``.wait_for_output(regex, timeout, since=0)`` (lines after ``.mark()``), ``.output()``,
  ``.stop(timeout=5.0) -> returncode`` (SIGINT to the group, then SIGTERM, then SIGKILL,
  each after ``timeout`` s).
* ``ProcessGroup(env=None, domain_id=None, echo=None)``: context manager; ``.start(...)``
  as start_node; ``.dead()`` lists children that exited; ``.stop_all(timeout)`` stops
  in reverse start order (so a recorder started first is stopped last) and returns the
  exit codes by name.
* ``node_env(env=None, domain_id=None) -> dict``: the environment children get
  (with ``FASTDDS_DEFAULT_PROFILES_FILE`` = :func:`fastdds_profile`, the shipped
  ``config/fastdds_localhost.xml``, unless the caller's environment names a profile,
  and ``DRILL_RIG_PARENT_PID``: every child dies with this process however it dies,
  SIGKILL included, :mod:`drill_rig.lifeline`).

:class:`ProcessError` is raised when a child dies or is not ready in time; its message
carries the child's last output lines.
"""

from __future__ import annotations

import atexit
import collections
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import TextIO

from drill_rig import interface as itf
from drill_rig.lifeline import PARENT_ENV
from drill_rig.transport.fastdds import fastdds_profile, free_stuck_shm, use_profile
from drill_rig.transport.status import StatusMonitor

OUTPUT_LINES = 2000           # lines of a child's output kept for error messages
DEFAULT_STOP_TIMEOUT_S = 5.0


class ProcessError(RuntimeError):
    """A child process died, or did not get ready in time."""


_monitors: dict[int | None, StatusMonitor] = {}
_monitors_lock = threading.Lock()


def status_monitor(domain_id: int | None) -> StatusMonitor:
    """The one :class:`StatusMonitor` of this process for a ROS domain (created on first
    use, closed at exit)."""
    with _monitors_lock:
        monitor = _monitors.get(domain_id)
        if monitor is None:
            if not _monitors:
                atexit.register(close_monitors)
            monitor = _monitors[domain_id] = StatusMonitor(domain_id)
        return monitor


def close_monitors() -> None:
    with _monitors_lock:
        for monitor in _monitors.values():
            monitor.close()
        _monitors.clear()


def node_env(env: Mapping[str, str] | None = None, domain_id: int | None = None) -> dict:
    """The environment of a child node: ``env`` (default os.environ) with local discovery,
    the domain id (given, else the inherited one), unbuffered Python output, and the
    shipped Fast DDS profile (:func:`fastdds_profile`) unless ``env`` names one."""
    out = dict(os.environ if env is None else env)
    out["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    use_profile(out)
    if domain_id is not None:
        if isinstance(domain_id, bool) or not 0 <= int(domain_id) <= 232:
            raise ValueError(f"domain_id = {domain_id!r}: must be an integer in [0, 232]")
        out["ROS_DOMAIN_ID"] = str(int(domain_id))
    out["PYTHONUNBUFFERED"] = "1"
    out[PARENT_ENV] = str(os.getpid())      # the child dies with us (drill_rig.lifeline)
    return out


class NodeProcess:
    """One drill_rig node running as a child process in its own process group."""

    def __init__(self, name: str, cmd: list[str], env: dict, ready: str | None = None,
                 echo: TextIO | None = None):
        self.name = name
        self.cmd = cmd
        self.ready_pattern = ready
        domain = env.get("ROS_DOMAIN_ID")
        self.domain_id = int(domain) if domain else None
        self._lines: collections.deque[str] = collections.deque(maxlen=OUTPUT_LINES)
        self._cond = threading.Condition()
        self._n_lines = 0
        self._echo = echo
        self.popen = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL,
                                      stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                      start_new_session=True, text=True, bufsize=1)
        self.pid = self.popen.pid
        self._reader = threading.Thread(target=self._read, name=f"{name}-output",
                                        daemon=True)
        self._reader.start()

    def __repr__(self) -> str:
        state = "running" if self.alive() else f"exited {self.returncode}"
        return f"NodeProcess({self.name!r}, pid={self.pid}, {state})"

    def _read(self) -> None:
        for line in self.popen.stdout:
            line = line.rstrip("\n")
            with self._cond:
                self._lines.append(line)
                self._n_lines += 1
                self._cond.notify_all()
            if self._echo is not None:
                try:
                    print(f"[{self.name}] {line}", file=self._echo, flush=True)
                except (OSError, ValueError):
                    pass
        with self._cond:
            self._cond.notify_all()

    # ------------------------------------------------------------------ state
    def alive(self) -> bool:
        return self.popen.poll() is None

    @property
    def returncode(self) -> int | None:
        return self.popen.poll()

    def output(self, last: int | None = None) -> str:
        """The child's output lines kept so far (the ``last`` ones if given)."""
        with self._cond:
            lines = list(self._lines)
        return "\n".join(lines[-last:] if last else lines)

    def _error(self, what: str) -> ProcessError:
        return ProcessError(f"{self.name} (pid {self.pid}) {what}; last output:\n"
                            f"{self.output(last=30)}")

    def mark(self) -> int:
        """The number of output lines so far (for ``wait_for_output(since=...)``)."""
        with self._cond:
            return self._n_lines

    def wait_for_output(self, pattern: str, timeout: float, since: int = 0) -> str:
        """Wait until a line matching the regex ``pattern`` appears; that line.

        Only lines after the first ``since`` (a :meth:`mark`) count. ProcessError if the
        child exits first or ``timeout`` seconds pass.
        """
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        with self._cond:
            seen = since
            while True:
                first = self._n_lines - len(self._lines)   # number of the oldest kept line
                for line in list(self._lines)[max(seen - first, 0):]:
                    if regex.search(line):
                        return line
                seen = self._n_lines
                if not self.alive() and not self._reader.is_alive():
                    raise self._error(f"exited with code {self.returncode} before printing "
                                      f"{pattern!r}")
                left = deadline - time.monotonic()
                if left <= 0:
                    raise self._error(f"printed no line matching {pattern!r} within "
                                      f"{timeout:g} s")
                self._cond.wait(min(left, 0.2))

    def status(self) -> dict | None:
        """The child's last status message (a dict, see drill_rig.transport.status)."""
        return status_monitor(self.domain_id).status_of(self.pid)

    def wait_status(self, state: str | None, timeout: float,
                    accept: Callable[[dict], bool] | None = None) -> dict:
        """Wait until the child's status is ``state`` (any state if None) and, with
        ``accept``, passes that test; the status. ProcessError if the child exits first
        or ``timeout`` seconds pass."""
        monitor = status_monitor(self.domain_id)
        deadline = time.monotonic() + timeout
        while True:
            status = monitor.status_of(self.pid)
            if (status is not None and (state is None or status.get("state") == state)
                    and (accept is None or accept(status))):
                return status
            if not self.alive():
                raise self._error(f"exited with code {self.returncode} before reporting "
                                  f"status {state or 'any'!r}")
            if time.monotonic() >= deadline:
                seen = "no status" if status is None else f"status {status}"
                raise self._error(f"did not report status {state or 'any'!r} within "
                                  f"{timeout:g} s ({seen})")
            time.sleep(0.05)

    def wait_ready(self, timeout: float = 30.0) -> None:
        """Wait until the node is up: its first status message (``starting`` or later),
        or, if start_node was given ``ready=REGEX``, a matching output line."""
        if self.ready_pattern:
            self.wait_for_output(self.ready_pattern, timeout)
        else:
            self.wait_status(None, timeout)

    # ------------------------------------------------------------------ stopping
    def send(self, sig: int) -> None:
        """Send ``sig`` to the child's process group (ignored if it has exited)."""
        if self.alive():
            try:
                os.killpg(self.pid, sig)
            except ProcessLookupError:
                pass

    def stop(self, timeout: float = DEFAULT_STOP_TIMEOUT_S) -> int:
        """SIGINT, then SIGTERM, then SIGKILL (each after ``timeout`` s); the exit code."""
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if not self.alive():
                break
            self.send(sig)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                continue
        else:
            self.popen.wait(timeout)
        # the group may hold grandchildren; they go with the leader
        try:
            os.killpg(self.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        self._reader.join(timeout=2.0)
        if self.popen.stdout is not None:
            self.popen.stdout.close()
        return self.popen.returncode


def node_command(name: str, args: Sequence[str] = (), namespace: str | None = None,
                 ros_args: Sequence[str] = ()) -> list[str]:
    """``python -m drill_rig.cli NAME ARGS [--ros-args -r __ns:=NS ROS_ARGS]``."""
    cmd = [sys.executable, "-m", "drill_rig.cli", name, *map(str, args)]
    extra = []
    if namespace:
        ns = namespace if namespace.startswith("/") else "/" + namespace
        extra += ["-r", f"__ns:={ns}"]
    extra += [str(a) for a in ros_args]
    if extra:
        if "--ros-args" in cmd:
            cmd += extra
        else:
            cmd += ["--ros-args", *extra]
    return cmd


def start_node(name: str, args: Sequence[str] = (), env: Mapping[str, str] | None = None,
               namespace: str | None = None, domain_id: int | None = None,
               ros_args: Sequence[str] = (), ready: str | None = None,
               echo: TextIO | None = None) -> NodeProcess:
    """Start ``drill-rig NAME ARGS`` as a child process; see the module docstring."""
    return NodeProcess(name, node_command(name, args, namespace, ros_args),
                       node_env(env, domain_id), ready=ready, echo=echo)


class ProcessGroup:
    """A set of node processes, all stopped when the ``with`` block ends."""

    def __init__(self, env: Mapping[str, str] | None = None, domain_id: int | None = None,
                 echo: TextIO | None = None):
        self.env = env
        self.domain_id = domain_id
        self.echo = echo
        self.processes: list[NodeProcess] = []

    def start(self, name: str, args: Sequence[str] = (), namespace: str | None = None,
              ros_args: Sequence[str] = (), ready: str | None = None,
              env: Mapping[str, str] | None = None) -> NodeProcess:
        proc = start_node(name, args, env=env if env is not None else self.env,
                          namespace=namespace, domain_id=self.domain_id, ros_args=ros_args,
                          ready=ready, echo=self.echo)
        self.processes.append(proc)
        return proc

    def dead(self) -> list[NodeProcess]:
        """Children that have exited."""
        return [p for p in self.processes if not p.alive()]

    def stop_all(self, timeout: float = DEFAULT_STOP_TIMEOUT_S) -> dict[str, int]:
        """Stop every child, last started first; exit codes by name (``name#2`` if twice)."""
        if any((p.returncode or 0) < 0 for p in self.processes):
            # a child already killed outright (a signal) may have left a port semaphore of
            # Fast DDS's shared memory taken that a survivor waits on: freed first, so that
            # the survivors can stop cleanly (a recorder closing its bag)
            free_stuck_shm()
        codes: dict[str, int] = {}
        for proc in reversed(self.processes):
            key = proc.name
            n = 2
            while key in codes:
                key, n = f"{proc.name}#{n}", n + 1
            codes[key] = proc.stop(timeout)
        if -signal.SIGKILL in codes.values():
            # a child killed outright can leave Fast DDS shared memory that no later
            # participant gets past (this process's own included: its status monitor)
            free_stuck_shm()
        return dict(reversed(list(codes.items())))

    def __enter__(self) -> ProcessGroup:
        return self

    def __exit__(self, *exc) -> None:
        self.stop_all()


def rig_remaps(namespace: str | None) -> list[str]:
    """The ``--ros-args`` remaps that give the nodes of a rig in ``namespace`` its own
    ``/clock`` and ``/diagnostics`` (``-r /clock:=/NS/clock -r
    /diagnostics:=/NS/diagnostics``; none without a namespace). Every node of the rig
    gets them (plant, filter, recorder), so two simulated-time plants in two namespaces
    keep their own time, each rig's time source follows its own plant, and each bag holds
    its own rig's diagnostics."""
    ns = (namespace or "").strip("/")
    if not ns:
        return []
    return [arg for topic in (itf.CLOCK, itf.DIAGNOSTICS)
            for arg in ("-r", f"{topic}:=/{ns}{topic}")]


def subscriber_gate(recording: bool, filtering: bool = True,
                    experiment: bool = False, controller: bool = False) -> str:
    """The plant's wait_for_subscribers for the processes we start beside it: the filter
    on the encoder and LVDT topics, a recorder on every sensor topic, a controller on the
    encoder topic, and an experiment's
    progress publisher (the plant paces on it), so that simulated time starts only when
    DDS discovery has matched them (a sample published before that is lost for them,
    and an experiment that joins late finds the plant far ahead; discovery can take
    seconds on a busy host)."""
    raw = int(filtering) + int(recording)
    gate = {itf.JOINT_STATES: raw + int(controller), itf.LATERAL_DISPLACEMENT: raw}
    if recording:
        gate.update({itf.BRAKE_FORCE: 1, itf.TRUE_STATE: 1, itf.APPLIED_VOLTAGE: 1})
    if experiment:
        gate[itf.EXPERIMENT_PROGRESS] = 1
    return ",".join(f"{k}:{n}" for k, n in gate.items() if n)


__all__ = ["NodeProcess", "ProcessGroup", "ProcessError", "start_node", "node_env",
           "subscriber_gate", "rig_remaps", "node_command", "fastdds_profile", "status_monitor"]
