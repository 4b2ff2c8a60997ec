"""The event-aware flow the shooting methods run on: fixed-time runs, runs to the stick
onset, the unknown state entries, and the voltage without the amplifier's limit."""

import numpy as np
import pytest

from drill_sim import make_model
from drill_sim.continuation.engine import EvaluationError
from drill_sim.periodic.flow import SHOOTING_RTOL, Flow, analysis_voltage, free_indices


def test_a_run_to_the_section_ends_at_the_stick_onset_and_counts_the_runs(torsional):
    flow = Flow(torsional, 3.0)
    before = Flow.total_runs()
    first = flow.to_section(torsional.rest_state())
    assert first.signature[-1] == "stick_lower" and first.y[torsional.OMEGA_L] == 0.0
    # from the onset, the next onset is one stick-slip period later, and a fixed-time run
    # over that period lands on the same state
    again = flow.to_section(first.y)
    fixed = flow.run(first.y, again.T)
    assert fixed.T == pytest.approx(again.T, rel=1e-12)
    assert np.allclose(fixed.y[1:], again.y[1:], atol=1e-6)
    assert flow.n_runs == 3 and Flow.total_runs() == before + 3
    assert flow.rtol == SHOOTING_RTOL


def test_a_flow_that_never_sticks_is_an_evaluation_error(torsional):
    flow = Flow(torsional, 8.0)   # above fold E: steady rotation, no stick
    y0 = torsional.rest_state()
    y0[torsional.OMEGA_L] = 8.0
    with pytest.raises(EvaluationError, match="does not reach the section"):
        flow.to_section(y0, t_max=5.0)


def test_free_indices_drop_the_cyclic_angle_the_stick_speed_and_locked_lateral_states(
        torsional, full_params):
    assert free_indices(torsional, stick=False).tolist() == [1, 2, 3]
    assert free_indices(torsional, stick=True).tolist() == [1, 2]
    full = make_model(full_params)
    assert free_indices(full, stick=False).tolist() == [1, 2, 3, 4, 5, 6, 7]
    locked = make_model(full_params.replace(lateral_fixed=True))
    assert free_indices(locked, stick=False).tolist() == [1, 4, 5]


def test_the_analysis_voltage_is_not_saturated_by_the_amplifier():
    v = analysis_voltage(12.0)
    assert v.constant == 12.0 and v.limit == float("inf")
