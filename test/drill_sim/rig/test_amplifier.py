"""Claims about drill_sim.rig.amplifier (section 3.1: the amplifier's +-voltage_limit)."""

import math

import numpy as np
import pytest

from drill_sim.model.inputs import InputError
from drill_sim.rig.amplifier import Amplifier, CommandRejected


def test_the_watchdog_fires_timeout_seconds_after_the_last_command_and_a_command_resumes():
    amp = Amplifier(limit=5.0, timeout=0.5)
    assert amp.timeout_at() == math.inf and amp.output == 0.0     # no command yet
    assert amp.apply(1.0, 3.0) == [] and amp.timeout_at() == 1.5
    notice = amp.time_out(1.5, 3.0)
    assert (notice.level, notice.text) == (
        "warning", "no motor_voltage for 0.5 s: voltage falls from 3 V to 0 V")
    assert amp.output == 0.0 and amp.timeout_at() == math.inf
    assert [n.text for n in amp.apply(2.0, 1.0)] == ["motor_voltage resumed: 1 V"]
    assert amp.output == 1.0
    amp.timeout = 0.0
    assert amp.timeout_at() == math.inf                             # 0 = never


def test_numbers_of_any_kind_pass_the_check_and_others_are_rejected_naming_them():
    amp = Amplifier(limit=5.0)
    assert amp.check(0.0, np.float32(2.5), 0.0) == 2.5 and amp.check(0.0, 3, 0.0) == 3.0
    for bad in (math.nan, True, None, "1"):
        with pytest.raises(CommandRejected, match=f"= {bad!r} V rejected.*keeping 1.5 V"):
            amp.check(0.0, bad, 1.5)
    for limit in (0.0, -1.0, math.inf):
        with pytest.raises(InputError, match="voltage_limit"):
            Amplifier(limit=limit)
    with pytest.raises(InputError, match="command_timeout = -1.0 s"):
        Amplifier(limit=5.0, timeout=-1.0)
