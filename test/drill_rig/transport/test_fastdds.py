"""Claims about drill_rig.transport.fastdds: the shipped profile, unless the user chose one."""

from drill_rig.transport.fastdds import PROFILE_VARS, fastdds_profile, use_profile


def test_the_shipped_profile_is_used_unless_a_profile_is_set():
    profile = fastdds_profile()
    assert profile is not None and profile.endswith("config/fastdds_localhost.xml")
    env = {}
    assert use_profile(env) == profile and env == {"FASTDDS_DEFAULT_PROFILES_FILE": profile}
    for name in PROFILE_VARS:
        env = {name: "/home/me/mine.xml"}
        assert use_profile(env) is None and env == {name: "/home/me/mine.xml"}



def test_shared_memory_left_by_killed_processes_goes_and_a_living_ones_stays(tmp_path):
    """A segment or port whose lock file nobody holds belongs to a dead process (Fast
    DDS holds an flock on it while it lives): its files go, with a port's semaphore;
    a held lock keeps its files; files of others stay."""
    import fcntl

    from drill_rig.transport.fastdds import clean_dead_shm

    dead = ["fastdds_0123456789abcdef", "fastdds_0123456789abcdef_el", "fastdds_port7411",
            "fastdds_port7411_el", "sem.fastdds_port7411_mutex"]
    alive = ["fastdds_fedcba9876543210", "fastdds_fedcba9876543210_el"]
    other = ["lttng-ust-wait-6", "fastdds_notalock"]
    for name in dead + alive + other:
        (tmp_path / name).write_bytes(b"x")
    with open(tmp_path / alive[1], "ab") as held:
        fcntl.flock(held, fcntl.LOCK_EX)          # a living owner
        removed = clean_dead_shm(tmp_path)
    assert sorted(removed) == sorted(dead)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(alive + other)
    assert clean_dead_shm(tmp_path / "missing") == []


def test_a_port_its_creator_never_initialised_goes_and_initialised_ones_stay(tmp_path):
    """boost's open_or_create spins for ever on a segment whose first word still says
    uninitialised (0) or initialising (1), or on an empty file: older than min_age_s such
    a file (with its locks and a port's semaphore) goes, even beside living participants;
    an initialised one (2), dead or alive, and a young one stay."""
    import os
    import time

    from drill_rig.transport.fastdds import free_stuck_shm

    def segment(name, head, age):
        (tmp_path / name).write_bytes(head)
        t = time.time() - age
        os.utime(tmp_path / name, (t, t))

    segment("fastdds_port7024", bytes(64), 10)                     # created, never set
    segment("fastdds_0123456789abcdef", (1).to_bytes(4, "little") + bytes(60), 10)
    segment("fastdds_port7026", b"", 10)                           # not even truncated
    segment("fastdds_port7025", (2).to_bytes(4, "little") + bytes(60), 10)
    segment("fastdds_port7027", bytes(64), 0)                      # being created now
    for extra in ("fastdds_port7024_el", "sem.fastdds_port7024_mutex",
                  "fastdds_0123456789abcdef_el", "fastdds_port7025_el"):
        (tmp_path / extra).write_bytes(b"")
    removed = free_stuck_shm(tmp_path, wait_s=0.01)
    assert sorted(removed) == sorted([
        "fastdds_port7024", "fastdds_port7024_el", "sem.fastdds_port7024_mutex",
        "fastdds_0123456789abcdef", "fastdds_0123456789abcdef_el", "fastdds_port7026"])
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "fastdds_port7025", "fastdds_port7025_el", "fastdds_port7027"]


def test_a_port_semaphore_left_taken_is_unlinked_and_a_free_one_stays():
    """A process killed while it held a port's semaphore leaves it at 0: unlinked after
    the wait, so a new participant creates a fresh one; a free one is taken, given back
    and kept."""
    import ctypes
    import os
    import time

    from drill_rig.transport.fastdds import free_stuck_port_mutexes

    libc = ctypes.CDLL(None, use_errno=True)
    libc.sem_open.restype = ctypes.c_void_p
    libc.sem_open.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_uint, ctypes.c_uint]
    names = {0: "fastdds_port99991_mutex", 1: "fastdds_port99990_mutex"}   # by value
    try:
        for value, name in names.items():
            assert libc.sem_open(f"/{name}".encode(), os.O_CREAT, 0o600, value)
        t0 = time.monotonic()
        assert free_stuck_port_mutexes(wait_s=0.2) == [f"sem.{names[0]}"]
        assert time.monotonic() - t0 >= 0.2
        assert os.path.exists(f"/dev/shm/sem.{names[1]}")
        assert not os.path.exists(f"/dev/shm/sem.{names[0]}")
    finally:
        for name in names.values():
            if os.path.exists(f"/dev/shm/sem.{name}"):
                os.remove(f"/dev/shm/sem.{name}")
