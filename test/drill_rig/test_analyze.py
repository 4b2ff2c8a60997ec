"""drill-rig analyze on the sample bags: the classes and numbers the model gives, the
figures, and a truncated or missing bag reported clearly."""

import csv
from pathlib import Path

import numpy as np
import pytest

from drill_rig.analyze import main
from drill_sim import load_parameters, make_model
from drill_sim.equilibria.points import equilibrium
from drill_sim.io.bags import read_record
from drill_sim.measure.steady_state import classify
from drill_sim.model.inputs import VoltageSchedule
from drill_sim.simulate.simulator import simulate

BAGS = Path(__file__).resolve().parents[2] / "bags"


def need(name: str) -> Path:
    bag = BAGS / name
    if not (bag / "metadata.yaml").is_file():
        pytest.fail(f"sample bag {bag} is missing (make it with bags/make_samples.py)")
    return bag


def rows_of(path: Path) -> list[dict]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def upsweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("upsweep")
    assert main([str(need("torsional_upsweep")), "--output-dir", str(out)]) == 0
    return out, rows_of(out / "steps.csv")


def test_up_sweep_stick_slip_below_fold_e_equilibrium_above(upsweep):
    """Stepping up from rest, the torsional rig stays on the stick-slip branch until fold E
    (3.835 V, section 4.3.1) and turns at its equilibrium speed (4.3.1) above it."""
    _, rows = upsweep
    steps = {float(r["voltage"]): r for r in rows if float(r["voltage"]) > 0}
    assert sorted(steps) == [2.0, 3.0, 4.0, 5.0]
    for u in (2.0, 3.0):
        assert steps[u]["class"] == "limit_cycle", steps[u]
        assert abs(float(steps[u]["omega_l_min_mean"])) < 0.1      # it sticks: minima ~0
        assert steps[u]["direction"] == "up"
    params = load_parameters("torsional")
    for u in (4.0, 5.0):
        assert steps[u]["class"] == "equilibrium", steps[u]
        assert float(steps[u]["omega_l_mean"]) == pytest.approx(
            equilibrium(params, u).omega, rel=0.01)


def test_up_sweep_classes_and_numbers_are_the_models_for_the_same_voltages(upsweep):
    """The simulation core, driven by the voltage the plant applied (read from the bag),
    gives the same class per step, and the same numbers, on the same windows."""
    _, rows = upsweep
    rec = read_record(need("torsional_upsweep"))
    change = np.flatnonzero(np.diff(rec.u) != 0) + 1
    sched = VoltageSchedule(np.r_[0.0, rec.t[change]], np.r_[0.0, rec.u[change]])
    model = make_model(load_parameters("torsional"))
    result = simulate(model, float(rec.t[-1]) + 0.01, sched)
    for row in rows:
        t = np.arange(float(row["t_start"]), float(row["t_end"]), 1e-3)
        ref = classify(t, result.sample(t)["omega_l"])
        assert row["class"] == ref.cls, (row, ref)
        assert float(row["omega_l_mean"]) == pytest.approx(ref.mean, rel=0.02, abs=1e-3)
        if ref.cls == "limit_cycle":
            assert float(row["period"]) == pytest.approx(ref.period, rel=0.03)
            assert float(row["omega_l_max_mean"]) == pytest.approx(ref.max_mean, rel=0.05)


def test_the_3V_stick_slip_in_the_bag_is_the_models_limit_cycle(tmp_path):
    out = tmp_path / "an"
    assert main([str(need("torsional_3V")), "-o", str(out)]) == 0
    row = next(r for r in rows_of(out / "steps.csv") if float(r["voltage"]) == 3.0)
    assert row["class"] == "limit_cycle"
    model = make_model(load_parameters("torsional"))
    tr = simulate(model, 40.0, 3.0).sample(np.arange(20.0, 40.0, 1e-3))
    ref = classify(tr.t, tr["omega_l"])
    assert float(row["period"]) == pytest.approx(ref.period, rel=0.03)
    assert float(row["omega_l_max_mean"]) == pytest.approx(ref.max_mean, rel=0.05)
    assert float(row["omega_l_mean"]) == pytest.approx(ref.mean, rel=0.05)


def test_the_figures_are_written(upsweep, tmp_path):
    out, _ = upsweep
    for name in ("bifurcation.png", "psd_omega_l.png"):
        assert (out / name).stat().st_size > 10_000, name
    assert not (out / "orbit.png").exists()          # torsional: no lateral motion
    full = tmp_path / "full"
    assert main([str(need("full_3V")), "-o", str(full)]) == 0
    for name in ("orbit.png", "bifurcation_r.png", "psd_omega_l.png"):
        assert (full / name).stat().st_size > 10_000, name
    row = next(r for r in rows_of(full / "steps.csv") if float(r["voltage"]) == 3.0)
    assert float(row["r_mean"]) > 0


def test_a_truncated_bag_is_analysed_as_far_as_recovered_and_says_so(tmp_path, capsys):
    src = need("torsional_3V")
    bad = tmp_path / "cut"
    bad.mkdir()
    for f in src.iterdir():
        (bad / f.name).write_bytes(f.read_bytes())
    last = sorted(bad.glob("*.mcap"))[-1]
    data = last.read_bytes()
    last.write_bytes(data[: len(data) * 3 // 4])
    assert main([str(bad), "-o", str(tmp_path / "an")]) == 0
    err = capsys.readouterr().err
    assert "truncated" in err and "recovered" in err and "not closed cleanly" in err
    assert (tmp_path / "an" / "steps.csv").is_file()


def test_bad_input_is_one_line_and_exit_code_2(tmp_path, capsys):
    assert main([str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"drill-rig: error: analyze: bag {str(tmp_path / 'missing')!r} does not "
                   "exist"]
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "junk_0.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 40)
    assert main([str(junk)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no readable messages" in err[0]
    assert main([str(need("torsional_3V")), "--namespace", "rig9"]) == 2
    assert "missing topic(s) /rig9/joint_states" in capsys.readouterr().err
    assert main([str(need("torsional_3V")), "--record", "-1"]) == 2
    assert "--record -1" in capsys.readouterr().err
