"""Claims about drill_sim.control.config: the shipped config/controllers.yaml is a ROS 2
parameter file whose laws and tunables all exist, and every problem with such a file is
one ParameterError line naming the file, the key and the value."""

from functools import partial

import pytest
from error_contract import one_line_error

from drill_sim.control.config import load_controller_config
from drill_sim.control.laws import controller_class
from drill_sim.model.parameters import ParameterError


def test_the_shipped_file_names_a_default_law_and_tunes_both_laws():
    c = load_controller_config()
    assert c.default in ("pi_speed", "soft_torque") and c.period == 0.001
    assert set(c.laws) == {"pi_speed", "soft_torque"}
    for name, values in c.laws.items():
        law = c.make(name)
        assert law.values() == {**{r.name: r.default for r in controller_class(name).tunables},
                                **values}
        assert values["setpoint"] == 5.0


def test_the_shipped_tuning_is_the_laws_defaults():
    """A law made without the file (the controller node's fallback) is the same law."""
    c = load_controller_config()
    for name, values in c.laws.items():
        defaults = {r.name: r.default for r in controller_class(name).tunables}
        assert {k: v for k, v in values.items() if k != "setpoint"} == \
            {k: defaults[k] for k in values if k != "setpoint"}


def test_overrides_win_over_the_file():
    law = load_controller_config().make("pi_speed", period=0.01, kp=-0.3)
    assert law.kp == -0.3 and law.period == 0.01 and law.ki == 0.2


def _write(tmp_path, body: str):
    p = tmp_path / "c.yaml"
    p.write_text("/**:\n  ros__parameters:\n" + body)
    return p


@pytest.mark.parametrize("body, needles", [
    ("    controller: pid\n", ["controller = 'pid'", "unknown controller"]),
    ("    controller: pi_speed\n    pi_speed: {kq: 1.0}\n", ["pi_speed.kq = 1.0",
                                                           "unknown tunable"]),
    ("    controller: pi_speed\n    pi_speed: {kp: .nan}\n", ["pi_speed.kp = nan"]),
    ("    controller: pi_speed\n    pi_speed: {ki: -1.0}\n", ["pi_speed.ki = -1.0"]),
    ("    controller: pi_speed\n    pi_speed: {kp: fast}\n", ["pi_speed.kp = 'fast'"]),
    ("    controller: pi_speed\n    pd_speed: {kp: 1.0}\n", ["'pd_speed'", "unknown key"]),
    ("    controller: pi_speed\n    pi_speed: 3\n", ["pi_speed = 3", "mapping"]),
    ("    controller: pi_speed\n    period: 0\n", ["period = 0"]),
    ("    pi_speed: {kp: 1.0}\n", ["missing key 'controller'"]),
    ("    controller: pi_speed\n    pi_speed: {kp: 1.0\n", ["malformed YAML", "line"]),
    ("    controller: pi_speed\n    controller: soft_torque\n", ["appears twice"]),
])
def test_a_bad_file_is_one_line_naming_the_file_key_and_value(tmp_path, body, needles):
    path = _write(tmp_path, body)
    msg = one_line_error(ParameterError, partial(load_controller_config, path))
    assert str(path) in msg
    for needle in needles:
        assert needle in msg, msg


def test_a_missing_file_is_named(tmp_path):
    msg = one_line_error(ParameterError, partial(load_controller_config, tmp_path / "no.yaml"))
    assert "no.yaml" in msg and "does not exist" in msg
