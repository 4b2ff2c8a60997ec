"""Fault injection at the drill-sim options: random finite and non-finite values,
extremes included, for --rate, --duration, --voltage, --kick, --hold and --set. Every
run ends with exit 0 or a one-line ``drill-sim: error:`` naming the option or value
(a cost estimate for what would take too long or too much memory): never a traceback,
never a hang (the durations that would be accepted are kept short here)."""

from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drill_sim.cli import main

FAST = settings(max_examples=30, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow,
                                       HealthCheck.function_scoped_fixture])
EXTREMES = ["0", "-0", "1e-300", "-1", "1e9", "1e12", "1e300", "-1e300", "inf", "-inf",
            "nan", "1e999", "0x10", "", "abc", "1_000"]
SHORT = ["0.2", "0.05"]
numbers = st.one_of(st.sampled_from(EXTREMES),
                    st.floats(allow_nan=True, allow_infinity=True).map(repr))
PARAMETER_NAMES = ["J_u", "k_theta", "T_sl", "b_u", "voltage_limit", "omega_sl",
                   "encoder_counts_upper"]


def _run(capsys, argv) -> tuple[int, str]:
    code = main(argv)
    err = capsys.readouterr().err
    return code, err


def _check(code: int, err: str, values) -> None:
    assert "Traceback" not in err
    if code != 0:
        assert code == 2, err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("drill-sim: error: "), err
        assert any(v in lines[0] for v in _forms(values)) or "--" in lines[0], err


def _forms(values):
    """Each value as given, its parts (T:VALUE) and their float reprs."""
    for v in values:
        for part in [v, *v.split(":")]:
            if part:
                yield part
                try:
                    yield repr(float(part))
                except ValueError:
                    pass


@FAST
@given(rate=numbers, duration=st.one_of(st.sampled_from(SHORT), numbers), voltage=numbers)
def test_extreme_rate_duration_and_voltage_never_give_a_traceback(tmp_path_factory, capsys,
                                                                  rate, duration, voltage):
    try:
        d = float(duration)
        r = float(rate)
    except ValueError:
        d = r = math.nan
    if 0 < d <= 1e6 and 0 < r and r * d <= 1e7 and not (d <= 1.0 and r <= 1e4):
        duration = "0.2"     # accepted and long: not what this test is about (kept short)
    out = tmp_path_factory.mktemp("sim") / "run.csv"
    code, err = _run(capsys, ["simulate", "--config", "torsional", "--voltage", voltage,
                              "--duration", duration, "--rate", rate, "--output", str(out)])
    _check(code, err, [rate, duration, voltage])


@FAST
@given(name=st.sampled_from(PARAMETER_NAMES), value=numbers,
       kick=st.sampled_from(["0.1:1e300", "0.1:nan", "0.1:3", "-1:1", "0.1:1e9"]))
def test_extreme_parameters_and_perturbations_never_give_a_traceback(tmp_path_factory, capsys,
                                                                     name, value, kick):
    out = tmp_path_factory.mktemp("sim") / "run.csv"
    code, err = _run(capsys, ["simulate", "--config", "torsional", "--voltage", "3",
                              "--duration", "0.2", "--set", f"{name}={value}",
                              "--kick", kick, "--output", str(out)])
    _check(code, err, [value, name, kick])


def test_the_cost_of_a_huge_run_is_named_and_it_is_refused(capsys, tmp_path):
    code, err = _run(capsys, ["simulate", "--config", "torsional", "--voltage", "3",
                              "--duration", "5", "--rate", "1e9", "--output",
                              str(tmp_path / "x.csv")])
    assert code == 2 and "--rate 1e+09 over --duration 5 s is 5e+09 samples, about" in err
    assert "GB of CSV" in err and "refused" in err
    code, err = _run(capsys, ["simulate", "--config", "torsional", "--voltage", "3",
                              "--duration", "1e12", "--output", str(tmp_path / "x.csv")])
    assert code == 2 and "years of computation" in err and "refused" in err


def test_the_other_commands_refuse_what_would_not_end_naming_the_cost(capsys, tmp_path):
    """excitation, bifurcation, the closed-loop scan and the demo: a size or a range that would
    exhaust memory or run for days is refused at once, with what it would cost."""
    code, err = _run(capsys, ["excitation", "--kind", "quasi-random", "--duration", "1e12",
                              "--output", str(tmp_path / "u.csv")])
    assert code == 2 and "1e+14 steps of the 10 ms grid, about 3.8 PB of CSV; refused" in err
    code, err = _run(capsys, ["bifurcation", "--config", "torsional", "--range", "0",
                              "1e300"])
    assert code == 2 and "--range 1e+300 V: beyond +-1000 V" in err
    loop = ["bifurcation", "--config", "torsional", "--controller", "pi_speed",
            "--parameter", "setpoint", "--range", "1", "10"]
    code, err = _run(capsys, loop + ["--points", "100000000"])
    assert code == 2 and "--points '100000000': at most 10000" in err
    code, err = _run(capsys, loop + ["--points", "3", "--simulate", "1e9"])
    assert code == 2 and "in all 3e+09 s would take about 34.7 days" in err
    assert "refused" in err
    code, err = _run(capsys, ["demo", "--duration", "1e12", "--output-dir",
                              str(tmp_path / "demo")])
    assert code == 2 and "for each of the 8 runs, in all 8e+12 s would take about 254 " \
        "years" in err
    assert not list(tmp_path.iterdir())          # nothing written on the way
