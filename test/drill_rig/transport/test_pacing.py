"""Claims about drill_rig.transport.pacing: the ticks of a timer callback, without ROS."""

import time
from types import SimpleNamespace

import numpy as np

from drill_rig.transport import cdr
from drill_rig.transport.pacing import ACK_BATCH, ACK_EVERY, Followers, TickSchedule


class _Plant:
    """What the schedule reads: t and rate; run(n) is what the node does with a batch."""

    def __init__(self, rate=1000.0):
        self.rate, self.k = rate, 0

    @property
    def t(self):
        return self.k / self.rate

    def run(self, schedule, per_tick=False):
        sizes = []
        for n in schedule.batches(self, per_tick=per_tick):
            sizes.append(n)
            self.k += n
        return sizes


def test_real_time_runs_the_ticks_due_by_the_wall_clock_in_10_ms_chunks():
    plant, warnings = _Plant(), []
    schedule = TickSchedule(False, 0.0, None, lambda: None, warnings.append)
    assert schedule.factor == 1.0 and schedule.timer_period(1000.0) == 0.001
    schedule.reanchor(0.0)
    time.sleep(0.05)
    sizes = plant.run(schedule)
    # 50 ms slept (more on a loaded machine), below the lag that is dropped
    assert max(sizes) <= 10 and 50 <= sum(sizes) < 500
    assert warnings == []


def test_while_a_controller_answers_each_batch_is_one_tick_up_to_a_tick_per_wall_ms():
    """So the node takes the commands before every tick; faster, 10 ms per batch."""
    plant = _Plant()
    schedule = TickSchedule(False, 0.0, None, lambda: None, lambda text: None)
    schedule.reanchor(0.0)
    time.sleep(0.05)
    sizes = plant.run(schedule, per_tick=True)
    assert set(sizes) == {1} and 50 <= sum(sizes) < 500
    fast = _Plant(rate=5000.0)
    schedule.reanchor(0.0)
    time.sleep(0.02)
    sizes = fast.run(schedule, per_tick=True)
    assert max(sizes) == 50 and 100 <= sum(sizes) < 2500


def test_a_plant_time_is_due_at_its_wall_time_after_the_anchor():
    now = [5_000_000_000]
    schedule = TickSchedule(True, 2.0, None, lambda: None, None, clock_ns=lambda: now[0])
    schedule.reanchor(1.0)                     # plant time 1 s is due now
    assert schedule.due_in(1.0) == 0.0
    assert abs(schedule.due_in(1.5) - 0.25) < 1e-12    # at 2x, 0.5 s of plant in 0.25 s
    now[0] += 500_000_000
    assert abs(schedule.due_in(1.5) + 0.25) < 1e-12    # overdue


def test_a_lag_beyond_half_a_second_is_dropped_with_a_warning_in_real_time():
    plant, warnings = _Plant(), []
    schedule = TickSchedule(False, 0.0, None, lambda: None, warnings.append)
    schedule.reanchor(2.0)                     # the plant is two seconds behind
    assert plant.run(schedule) == [1]
    assert warnings == ["plant cannot keep up with real time at 1000 Hz: 2000 ticks "
                        "behind, dropping the lag"]


def _stamped(t):
    sec, nanosec = cdr.stamps([t])
    return cdr.joint_state_template(("a",), 0).encode(sec=sec, nanosec=nanosec)[0]


def test_unpaced_sim_time_waits_for_acknowledgements_and_for_a_follower():
    """Batches of ACK_BATCH ticks, an acknowledgement wait every ACK_EVERY ticks, and
    no batch while the follower is more than max_ahead behind its last stamp."""
    plant, acks = _Plant(), []
    stamps = [None]
    reader = SimpleNamespace(topic="/joint_states_filtered", publisher_count=lambda: 1,
                             take_latest=lambda: stamps[0])
    followers = Followers([reader], 0.5, lambda text: None)
    schedule = TickSchedule(True, 0.0, followers, lambda: acks.append(plant.k), None)
    assert schedule.timer_period(1000.0) == 0.001
    while plant.k < 2 * ACK_EVERY:             # no stamp yet: the follower does not count
        assert set(plant.run(schedule)) <= {ACK_BATCH}
    assert acks[:2] == [ACK_EVERY, 2 * ACK_EVERY]
    stamps[0] = _stamped(plant.t - 0.6)        # 0.6 s behind
    assert plant.run(schedule) == []
    stamps[0] = _stamped(plant.t - 0.4)
    assert plant.run(schedule)[:1] == [ACK_BATCH]


def test_a_follower_without_progress_for_two_seconds_is_left_behind_with_a_warning(
        monkeypatch):
    warnings = []
    reader = SimpleNamespace(topic="/experiment_progress", publisher_count=lambda: 1,
                             take_latest=lambda: _stamped(1.0))
    followers = Followers([reader], 0.5, warnings.append)
    assert followers.blocked(2.0)
    wall = time.monotonic() + 2.5
    monkeypatch.setattr(time, "monotonic", lambda: wall)
    assert not followers.blocked(2.0)
    assert warnings == ["/experiment_progress has not followed for 2 s (at 1.000 s, plant "
                        "at 2.000 s): going on without it"]
    reader.publisher_count = lambda: 0         # gone: no longer counts
    assert not followers.blocked(np.inf)


def test_paced_sim_time_runs_at_its_factor():
    plant = _Plant()
    schedule = TickSchedule(True, 5.0, None, lambda: None, None)
    # a tick per callback up to a tick per wall ms (a controller can answer between
    # ticks), at most 10 ms; faster than that, 10 ms batches
    assert schedule.timer_period(1000.0) == 0.01          # 5 ticks per wall ms
    assert schedule.timer_period(100.0) == 0.002
    assert schedule.timer_period(10.0) == 0.01
    schedule.set_factor(1.0, 0.0)
    assert schedule.timer_period(1000.0) == 0.001
    schedule.set_factor(5.0, 0.0)
    time.sleep(0.02)
    sizes = plant.run(schedule)
    assert max(sizes) <= 50 and 100 <= sum(sizes) < 2500   # 20 ms of wall time at 5x
