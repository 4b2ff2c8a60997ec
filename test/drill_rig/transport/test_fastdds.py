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
