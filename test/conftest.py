"""Shared fixtures: the shipped configurations and their models.

Every ROS process of the suite (nodes in this process and the children it starts, which
inherit the environment) stays on this host and on the suite's domain, also when pytest
is run directly instead of through ./scripts/test.
"""

import os

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"   # whatever the shell says
os.environ.setdefault("ROS_DOMAIN_ID", "42")

from drill_sim import load_parameters, make_model


def pytest_collection_modifyitems(items):
    """The kill tests last: a SIGKILLed node can leave Fast DDS state that blocks later
    participants (cleared after each, drill_rig.transport.fastdds.free_stuck_shm), and
    no other test should depend on that clearing."""
    items.sort(key=lambda item: "test_kill.py" in item.nodeid)


@pytest.fixture(scope="session", autouse=True)
def _no_dead_fast_dds_shared_memory():
    """The kill tests SIGKILL nodes; what such a process leaves of Fast DDS's shared
    memory can block a later node's start (drill_rig.transport.fastdds): all of it that is
    dead goes before the suite, when none of its participants runs yet, and what is stuck
    after it."""
    try:
        from drill_rig.transport.fastdds import clean_dead_shm, free_stuck_shm
    except ImportError:                  # drill_sim alone, without the ROS side
        yield
        return
    clean_dead_shm()
    yield
    free_stuck_shm()


@pytest.fixture(scope="session")
def torsional_params():
    return load_parameters("torsional")


@pytest.fixture(scope="session")
def full_params():
    return load_parameters("full")


@pytest.fixture(scope="session")
def torsional(torsional_params):
    return make_model(torsional_params)


@pytest.fixture(scope="session")
def full(full_params):
    return make_model(full_params)


@pytest.fixture
def run_bounded():
    """Run a command as its own process group; kill the group (by PID) and fail the test
    if it runs past ``timeout`` s. Returns (returncode, combined output)."""
    import os
    import signal
    import subprocess

    def run(cmd, env, timeout):
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, start_new_session=True)
        try:
            text, _ = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGINT)
            try:
                text, _ = proc.communicate(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                text, _ = proc.communicate()
            pytest.fail(f"{cmd[2:4]} did not finish in {timeout} s:\n{text[-3000:]}")
        return proc.returncode, text

    return run
