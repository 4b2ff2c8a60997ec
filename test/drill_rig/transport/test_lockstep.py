"""The lock-step bookkeeping without ROS (drill_rig.transport.lockstep.Registry): who
registers, who is waited for and how long, who is dropped and reported."""

from __future__ import annotations

from drill_rig.transport.lockstep import Registry


class _Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_a_controller_registers_by_answering_and_is_waited_for_at_every_sample():
    clock, reports = _Clock(), []
    r = Registry(1.0, reports.append, clock)
    assert r.ready(lambda: 0)          # nobody matched: run free
    r.start(1)
    assert not r.ready(lambda: 1)          # a matched newcomer: wait for its first answer
    r.answer(b"a", 1)
    assert r.ready(lambda: 1) and r.count == 1
    r.start(2)
    clock.now = 0.9
    assert not r.ready(lambda: 1)          # registered: wait for its answer to 2
    r.answer(b"a", 2)
    assert r.ready(lambda: 1) and reports == []


def test_a_silent_controller_is_dropped_after_the_timeout_and_registers_again():
    clock, reports = _Clock(), []
    r = Registry(0.5, reports.append, clock)
    r.start(1)
    r.answer(b"a", 1)
    assert r.ready(lambda: 1)
    r.start(2)
    clock.now = 0.6                       # killed: still matched, no answer
    assert r.ready(lambda: 1) and r.count == 0 and r.dropped == 1
    assert reports == [r.last_drop] and "did not answer sample 2 within 0.5 s" in reports[0]
    r.start(3)
    assert r.ready(lambda: 1)          # its stale match is not waited for again
    r.start(4)
    clock.now = 1.0
    assert not r.ready(lambda: 2)          # a new publisher: waited for once
    r.answer(b"b", 4)
    assert r.ready(lambda: 2) and r.count == 1 and r.last_drop is None
    assert r.time_left() == 0.0


def test_a_newcomer_that_never_answers_is_waited_for_once_then_the_plant_runs_free():
    clock = _Clock()
    r = Registry(0.5, lambda text: None, clock)
    r.start(1)
    assert not r.ready(lambda: 1)
    clock.now = 0.7
    assert r.ready(lambda: 1) and r.dropped == 0       # not registered: nobody to report
    r.start(2)
    assert r.ready(lambda: 1)
