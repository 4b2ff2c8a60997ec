"""Kill tests: SIGKILL, in turn, of the plant, the filter, the recorder, ``drill-rig up``
and ``drill-rig experiment`` during a recorded run. No process is left behind (every
child dies with its parent: drill_rig.lifeline), and the bag, recovered where the
recorder itself was killed (``drill-rig bag recover``), opens with rosbags' AnyReader
and the indexed mcap reader and holds every message up to at most the stated bound
(drill_sim.io.bags.CHUNK_MAX_S of log time) before the kill.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from ros_harness import domain_id  # noqa: E402

from drill_rig.processes import node_env  # noqa: E402
from drill_rig.transport.fastdds import free_stuck_shm  # noqa: E402
from drill_sim.io.bags import CHUNK_MAX_S, NS_PER_S  # noqa: E402

WAIT = 90.0          # s: start-up on a loaded 2-core machine
RUN_S = 4.0          # s of recording before the kill
SLACK_S = 1.0        # s: what the recorder had not yet taken from DDS when killed
RATE = 200.0
START_SLACK_S = 0.25  # s: the first sample in the bag (see _check_bag)


_STARTED: list[subprocess.Popen] = []     # the processes this module started


@pytest.fixture(autouse=True)
def _clear_what_the_killed_left():
    """Each test SIGKILLs a process: whatever of its session is still running after the
    test (a failed test's) is ended, and what it left stuck of Fast DDS's shared memory
    goes (the rest stays: other participants may still send to it)."""
    yield
    while _STARTED:
        proc = _STARTED.pop()
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)     # its own session: pgid = pid
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(5)
    free_stuck_shm()


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def _wait_gone(pids, timeout: float = 40.0) -> list[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        left = [p for p in pids if _alive(p)]
        if not left:
            return []
        time.sleep(0.2)
    left = [p for p in pids if _alive(p)]
    for p in left:                       # leave nothing behind for the next test
        try:
            os.kill(p, signal.SIGKILL)
        except OSError:
            pass
    return left


def _start(argv, log: Path, offset: int) -> subprocess.Popen:
    env = node_env(domain_id=domain_id(offset))
    env.pop("DRILL_RIG_PARENT_PID", None)     # the test is not their drill_rig parent
    proc = subprocess.Popen([sys.executable, "-m", "drill_rig.cli", *argv], env=env,
                            stdin=subprocess.DEVNULL, stdout=log.open("w"),
                            stderr=subprocess.STDOUT, start_new_session=True)
    _STARTED.append(proc)
    return proc


def _children(log: Path, proc: subprocess.Popen, pattern: str, n: int) -> dict[str, int]:
    """name -> pid of the children ``proc`` reports starting (lines '... (pid N)')."""
    deadline = time.monotonic() + WAIT
    while time.monotonic() < deadline:
        text = log.read_text()
        if re.search(pattern, text):
            found = dict(re.findall(r"(\w+) \(pid (\d+)\)", text))
            if len(found) >= n:
                return {k: int(v) for k, v in found.items()}
        if proc.poll() is not None:
            break
        time.sleep(0.2)
    proc.kill()
    raise AssertionError(f"no children reported; output:\n{log.read_text()[-3000:]}")


def _check_bag(bag: Path, t_kill: float) -> None:
    """The bag opens with both readers and holds joint_states up to the bound."""
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic.endswith("/joint_states")]
        times, stamps = [], []
        for conn, t, data in reader.messages(connections=conns):
            times.append(t)
            h = reader.deserialize(data, conn.msgtype).header.stamp
            stamps.append(h.sec + 1e-9 * h.nanosec)
        # real-time stamps are the node's ROS clock, epoch + plant time: the epoch from
        # the plant's /diagnostics
        diag = [c for c in reader.connections if c.topic.endswith("diagnostics")]
        epochs = [int(kv.value) for conn, _, data in reader.messages(connections=diag)
                  for status in reader.deserialize(data, conn.msgtype).status
                  for kv in status.values if kv.key == "stamp_epoch_ns"]
    assert times, f"no joint_states in {bag}"
    n_mcap = 0
    for f in sorted(bag.glob("*.mcap")):
        with f.open("rb") as fh:
            n_mcap += sum(1 for _ in make_reader(fh).iter_messages())
    assert n_mcap > 0
    last = times[-1] / NS_PER_S
    assert last >= t_kill - CHUNK_MAX_S - SLACK_S, (last, t_kill)
    # nothing lost inside the bag: the plant's ticks follow each other (a plant that
    # falls behind real time on a loaded machine may skip ahead: allow short gaps)
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    assert max(gaps) < CHUNK_MAX_S, max(gaps)
    # the plant's time started once the recorder was matched, in real time too: the bag
    # holds the run from (about) its first sample. The gate sees the writer's side of the
    # match; on a loaded machine the reader's side may follow some tens of ms later (one
    # run lost the first 65 ms), against 1.06 s before the gate held in real time
    # (the epoch moves when the plant re-anchors its clock, e.g. as the start gate opens:
    # the first sample's plant time is its stamp less the epoch in force then, the latest
    # one not after it)
    assert epochs, f"no stamp_epoch_ns on /diagnostics in {bag}"
    first = min(stamps[0] - e * 1e-9 for e in epochs if e * 1e-9 <= stamps[0])
    assert first <= START_SLACK_S, (stamps[0], sorted(set(epochs)))


def _up(tmp_path, offset):
    bag = tmp_path / "bag"
    log = tmp_path / "up.log"
    up = _start(["up", "--config", "torsional", "--bag", str(bag), "--rate", str(RATE)],
                log, offset)
    kids = _children(log, up, r"drill-rig up: running", 3)
    time.sleep(RUN_S)
    return up, kids, bag, log


def test_sigkill_of_up_leaves_no_orphan_and_a_complete_bag(tmp_path):
    up, kids, bag, log = _up(tmp_path, 41)
    t_kill = time.time()
    os.kill(up.pid, signal.SIGKILL)
    up.wait(10)
    assert _wait_gone(kids.values()) == [], log.read_text()[-2000:]
    _check_bag(bag, t_kill)                  # the recorder was stopped cleanly (SIGTERM)


def test_sigkill_of_the_recorder_loses_at_most_the_open_chunk(tmp_path):
    from drill_sim.io.recover import recover_bag

    up, kids, bag, log = _up(tmp_path, 42)
    t_kill = time.time()
    os.kill(kids["recorder"], signal.SIGKILL)
    assert up.wait(60) == 1                  # up saw it die and stopped the others
    assert _wait_gone(kids.values()) == []
    r = recover_bag(bag, tmp_path / "recovered")
    assert r.notes and r.n_messages > 0
    _check_bag(r.output, t_kill)


@pytest.mark.parametrize("victim", ["plant", "filter"])
def test_sigkill_of_a_node_stops_the_rest_and_the_bag_is_complete(tmp_path, victim):
    up, kids, bag, log = _up(tmp_path, 43 if victim == "plant" else 44)
    t_kill = time.time()
    os.kill(kids[victim], signal.SIGKILL)
    assert up.wait(60) == 1
    assert _wait_gone(kids.values()) == []
    _check_bag(bag, t_kill)


def test_sigkill_of_the_experiment_leaves_no_orphan(tmp_path):
    log = tmp_path / "exp.log"
    exp = _start(["experiment", "--config", "torsional", "--voltages", "3", "--sim-time",
                  "--settle", "2", "--first-settle", "2", "--record", "2", "--directions",
                  "up", "--rate", str(RATE), "--output", str(tmp_path / "exp.csv")],
                 log, 45)
    deadline = time.monotonic() + WAIT
    pids: list[int] = []
    while time.monotonic() < deadline and len(pids) < 2:
        pids = [int(p) for p in subprocess.run(["pgrep", "-P", str(exp.pid)],
                                               capture_output=True, text=True).stdout.split()]
        time.sleep(0.3)
    assert len(pids) >= 2, log.read_text()[-2000:]    # filter and plant started
    os.kill(exp.pid, signal.SIGKILL)
    exp.wait(10)
    assert _wait_gone(pids) == [], log.read_text()[-2000:]
    # written as it goes: the CSV (its header, then a row per finished step) is there
    assert (tmp_path / "exp.csv").read_text().startswith("voltage,direction")
