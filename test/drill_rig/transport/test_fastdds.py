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

