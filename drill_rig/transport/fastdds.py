"""The Fast DDS profile the drill_rig nodes run with: the one place that picks it.

Why it exists: two Fast DDS defaults cost the node suite its throughput on one host.
A subscriber descheduled for tens of milliseconds overflowed the default shared-memory
port (512 messages) at 5 kHz per topic, and the writer then resent what was dropped; and
writers send their periodic heartbeat every 3 s, while a writer learns that a reader
has a sample only from the reader's answer to a heartbeat, so the plant's wait for its
subscribers' acknowledgements in unpaced simulated time took 1.5 s per batch. The
shipped ``config/fastdds_localhost.xml`` (installed in ``share/drill_rig/config``)
gives big ports and a 5 ms heartbeat. Fast DDS reads ``FASTDDS_DEFAULT_PROFILES_FILE``
when rclpy initialises, so :func:`use_profile` must run before ``rclpy.init``; a
profile the user has chosen (either variable set) always stays.

:func:`clean_dead_shm` removes what processes killed with SIGKILL left of Fast DDS's
shared-memory transport (see there): the suite kills nodes on purpose. While other
participants run, only :func:`free_stuck_shm` is safe: it removes what is stuck for good
and nothing a living sender may still open.
"""

from __future__ import annotations

import errno
import os
import re
import time
from collections.abc import MutableMapping
from pathlib import Path

#: the shipped profile, in the config folder beside torsional.yaml and full.yaml
PROFILE_FILE = "fastdds_localhost.xml"
#: the variables through which a user chooses a profile file (new and old name)
PROFILE_VARS = ("FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE")


def fastdds_profile() -> str | None:
    """Path of the shipped Fast DDS profile, or None if it is not installed."""
    from drill_sim.model.parameters import config_dir

    folder = config_dir()
    path = folder / PROFILE_FILE if folder is not None else None
    return str(path) if path is not None and path.is_file() else None


def use_profile(env: MutableMapping[str, str] = os.environ) -> str | None:
    """Point ``env`` (default: this process's environment) at the shipped profile
    unless it names one already; the path set, or None if nothing was changed."""
    if any(env.get(name) for name in PROFILE_VARS):
        return None
    profile = fastdds_profile()
    if profile is not None:
        env["FASTDDS_DEFAULT_PROFILES_FILE"] = profile
    return profile


#: Fast DDS's shared-memory files (Linux): a segment ``fastdds_<16 hex>`` with its lock
#: ``..._el``, a port ``fastdds_port<N>`` with its lock ``..._el`` or ``..._sl`` and its
#: semaphore ``sem.fastdds_port<N>_mutex`` (older releases: ``fastrtps_``)
_SHM_LOCK = re.compile(r"^(fastdds|fastrtps)_(port\d{1,5}|[0-9a-z]{16})_(el|sl)$")
_SHM_SEGMENT = re.compile(r"^(fastdds|fastrtps)_(port\d{1,5}|[0-9a-z]{16})$")
#: the first word of a boost managed segment before its creator finished initialising it
_UNINITIALISED = (0, 1)


def clean_dead_shm(shm_dir: str | Path = "/dev/shm") -> list[str]:
    """Remove the Fast DDS shared-memory segments and ports whose owner has died, and
    what is stuck for good (:func:`free_stuck_shm`); the names removed. For when no
    participant of this host runs (the suite's start): a living sender re-creates a
    removed port when it next sends to it, and a sender stopped in that moment leaves a
    port nobody can open.

    Why: an owner holds an exclusive ``flock`` on each lock file while it lives. A
    process killed with SIGKILL (the suite's kill tests, a user's ``kill -9``) leaves
    its files behind. A lock file that can be locked has no owner: its segment or port
    goes, as Fast DDS's own ``fastdds shm clean`` does. Files of living processes stay.
    """
    folder = Path(shm_dir)
    removed = []
    for name in _names(folder):
        match = _SHM_LOCK.match(name)
        if match is None or _locked(folder / name):
            continue
        removed += _remove(folder, name[:-3], match[2].startswith("port"))
    return removed + free_stuck_shm(folder)


def free_stuck_shm(shm_dir: str | Path = "/dev/shm", min_age_s: float = 2.0,
                   wait_s: float = 1.0) -> list[str]:
    """Remove what no participant can get past, safe while others run; the names.

    * a segment or port whose creator died before initialising it: Fast DDS opens ports
      with boost's ``open_or_create``, which spins, for ever, while the file is empty or
      its first word still says uninitialised/initialising (0 or 1; a creator sets it to
      2 microseconds after creating the file) -- older than ``min_age_s``, it is stuck;
    * the port semaphores left taken (:func:`free_stuck_port_mutexes`).

    A new participant then creates a fresh file; one already spinning on the old one
    stays stuck (that is why ``ProcessGroup`` calls this as soon as a child was killed).
    """
    folder = Path(shm_dir)
    removed = []
    now = time.time()
    for name in _names(folder):
        match = _SHM_SEGMENT.match(name)
        if match is None:
            continue
        try:
            path = folder / name
            if now - path.stat().st_mtime < min_age_s:
                continue
            with open(path, "rb") as fh:
                head = fh.read(4)
        except OSError:
            continue
        if len(head) < 4 or int.from_bytes(head, "little") in _UNINITIALISED:
            removed += _remove(folder, name, match[2].startswith("port"))
    return removed + free_stuck_port_mutexes(folder, wait_s)


def _names(folder: Path) -> list[str]:
    """The files in ``folder`` (none if it cannot be read: no shared memory here)."""
    try:
        return os.listdir(folder)
    except OSError:
        return []


def _remove(folder: Path, base: str, port: bool) -> list[str]:
    """Remove a segment or port ``base`` with its lock files (and a port's semaphore)."""
    removed = []
    for file in [base, f"{base}_el", f"{base}_sl"] + ([f"sem.{base}_mutex"] if port else []):
        try:
            os.remove(folder / file)
            removed.append(file)
        except OSError:
            pass
    return removed


def free_stuck_port_mutexes(shm_dir: str | Path = "/dev/shm",
                            wait_s: float = 1.0) -> list[str]:
    """Unlink the Fast DDS port semaphores (``sem.fastdds_port<N>_mutex``) that stay
    taken for ``wait_s``; their names.

    Why: a port's semaphore guards a push into the port for microseconds; a process
    SIGKILLed in that moment never gives it back, and every later participant that
    opens the port (one of them is common to all participants of the host) blocks in
    its creation for ever. A new semaphore of that name lets the new ones start; the
    processes that hold the old one open keep it.
    """
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    libc.sem_open.restype = ctypes.c_void_p
    libc.sem_open.argtypes = [ctypes.c_char_p, ctypes.c_int]
    for name in ("sem_timedwait", "sem_post", "sem_close"):
        getattr(libc, name).argtypes = [ctypes.c_void_p] + (
            [ctypes.c_void_p] if name == "sem_timedwait" else [])

    class _Timespec(ctypes.Structure):
        _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]

    folder = Path(shm_dir)
    freed = []
    for name in filter(_PORT_MUTEX.match, _names(folder)):
        sem = libc.sem_open(f"/{name[len('sem.'):]}".encode(), 0)
        if not sem or sem == ctypes.c_void_p(-1).value:      # SEM_FAILED: gone meanwhile
            continue
        deadline = time.time() + wait_s
        ts = _Timespec(int(deadline), int((deadline % 1) * 1e9))
        if libc.sem_timedwait(sem, ctypes.byref(ts)) == 0:
            libc.sem_post(sem)
        elif ctypes.get_errno() == errno.ETIMEDOUT:
            try:
                os.remove(folder / name)
                freed.append(name)
            except OSError:
                pass
        libc.sem_close(sem)
    return freed


_PORT_MUTEX = re.compile(r"^sem\.(fastdds|fastrtps)_port\d{1,5}_mutex$")


def _locked(path: Path) -> bool:
    """Whether another process holds a lock on ``path`` (a lock we get is let go)."""
    import fcntl  # POSIX; Fast DDS keeps these files on Linux

    try:
        with open(path, "ab") as fh:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            fcntl.flock(fh, fcntl.LOCK_UN)
        return False
    except OSError:
        return True


__all__ = ["PROFILE_FILE", "PROFILE_VARS", "clean_dead_shm", "fastdds_profile",
           "free_stuck_port_mutexes", "free_stuck_shm", "use_profile"]
