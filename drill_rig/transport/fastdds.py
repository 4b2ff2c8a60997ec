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
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping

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


__all__ = ["PROFILE_FILE", "PROFILE_VARS", "fastdds_profile", "use_profile"]
