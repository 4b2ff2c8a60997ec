"""Write as you go, pick up with --resume: the results CSV grows a row per finished step
(on disk at once), and a rerun runs only the missing steps, led onto their branch."""

from __future__ import annotations

import numpy as np
import pytest

from drill_sim.experiment.controller import parse_steps
from drill_sim.experiment.sweep import (
    ResultsCsv,
    classify_step,
    plan_sweep,
    read_results_csv,
    resume_plans,
    split_plan,
)
from drill_sim.model.inputs import InputError


def _row(step: int, voltage: float, direction: str = "up"):
    t = np.linspace(0.0, 10.0, 200)
    return classify_step(voltage, direction, t, 2.0 + 0.0 * t, namespace="/rig1", step=step)


def test_each_row_is_on_disk_when_added_and_a_resumed_table_keeps_the_old_rows(tmp_path):
    path = tmp_path / "exp.csv"
    table = ResultsCsv(path)
    assert read_results_csv(path) == []                 # the header at once
    assert table.add([_row(0, 1.0)]) == 1
    assert [r.step for r in read_results_csv(path)] == [0]   # no close needed: a crash
    assert table.add([_row(0, 1.0), _row(1, 2.0)]) == 1       # keeps it
    assert [r.step for r in read_results_csv(path)] == [0, 1]
    again = ResultsCsv(path, read_results_csv(path))    # --resume: the file is kept
    again.add([_row(2, 3.0)])
    assert [r.step for r in again.finish()] == [0, 1, 2]
    assert [r.voltage for r in read_results_csv(path)] == [1.0, 2.0, 3.0]


def test_resume_runs_only_the_missing_steps_after_lead_ins_onto_the_branch():
    plan = plan_sweep([1.0, 2.0, 3.0, 4.0], ("up", "down"), settle=20.0, first_settle=40.0,
                      record=10.0)
    up, down = split_plan(plan, 2)
    # up sweep: steps 0, 1 done; down sweep (steps 4..7): none done
    resumed = resume_plans([up, down], {0, 1})
    first = resumed[0].steps
    assert [(s.voltage, s.lead_in) for s in first] == [(1.0, True), (2.0, True), (3.0, False),
                                                       (4.0, False)]
    assert first[0].settle == 40.0 and first[2].settle >= 20.0
    assert [s.index for s in first if not s.lead_in] == [2, 3]
    assert resumed[1] == down                           # untouched
    # every step done on one plant: that plant has nothing to run
    assert resume_plans([up, down], {0, 1, 2, 3}) == [down]
    assert resume_plans([up, down], set(range(8))) == []


def test_skip_steps_parse_and_name_a_bad_entry():
    assert parse_steps("0, 3,5") == {0, 3, 5} and parse_steps("") == set()
    with pytest.raises(InputError, match="'x' is not a step index"):
        parse_steps("1,x")
