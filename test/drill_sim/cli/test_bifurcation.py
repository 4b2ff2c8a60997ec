"""``drill-sim bifurcation``: bad input in one line, a shooting failure as a warning (an
error with --strict), the JSON and plot of a diagram, its variants and stability map."""

import json

import pytest

from drill_sim.cli import main


@pytest.mark.parametrize("argv, text", [
    (["--parameter", "k_thetaa", "--voltage", "1"], "unknown continuation parameter "
     "'k_thetaa'"),
    (["--range", "2", "1"], "need two finite numbers A < B"),
    (["--range", "0", "nan"], "not a finite number"),
    (["--variant", "T_sll=1"], "unknown parameter 'T_sll'"),
    (["--json", "/nonexistent/x.json"], "folder does not exist"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, argv, text):
    base = ["bifurcation", "--config", "torsional", "--range", "0", "1", "--equilibria-only"]
    assert main(base + argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("drill-sim: error:") and text in err[0]


def test_valid_parameter_names_are_listed(capsys):
    main(["bifurcation", "--config", "torsional", "--range", "0", "1", "--parameter", "x",
          "--voltage", "1", "--equilibria-only"])
    err = capsys.readouterr().err
    assert "k_theta" in err and "added_mass" in err and "T_sl" in err


def test_shooting_failure_is_reported_with_where(monkeypatch, capsys, tmp_path):
    import drill_sim.periodic.branches as pb

    def fail(*args, **kwargs):
        raise pb.ShootingError("shooting (period section) did not converge at u = 0.18 V: "
                               "iteration 7, residual 3e-2")
    monkeypatch.setattr(pb, "continue_periodic", fail)
    out = tmp_path / "d.json"
    argv = ["bifurcation", "--config", "torsional", "--range", "0", "0.3", "--json", str(out)]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "warning: periodic branch from the Hopf point B at u = 0.184877 V not computed" \
        in err and "residual 3e-2" in err
    doc = json.loads(out.read_text())
    assert any("not computed" in m for m in doc["messages"])
    assert main(argv + ["--strict"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Hopf point B at u = 0.184877 V" in err[0]


def test_cli_round_trip(tmp_path, capsys):
    out = tmp_path / "diagram.json"
    png = tmp_path / "diagram.png"
    assert main(["bifurcation", "--config", "full", "--range", "0", "12", "--equilibria-only",
                 "--json", str(out), "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert "hopf supercritical at u = 8.72" in text and "u_cc = 8.62" in text
    doc = json.loads(out.read_text())
    hopf = [b for b in doc["bifurcations"] if b["type"] == "hopf"]
    assert [h["label"] for h in hopf] == ["B", "C", "F", "G"]
    assert doc["markers"]["omega_c"] > 0
    assert any("amplifier" in m for m in doc["messages"])
    assert png.stat().st_size > 10000


def test_cli_variants_and_map(tmp_path, capsys):
    out, png = tmp_path / "v.json", tmp_path / "v.png"
    assert main(["bifurcation", "--config", "torsional", "--range", "0", "5",
                 "--equilibria-only", "--variant", "T_sl=0.2", "--map", "T_cl", "0.04", "0.06",
                 "--json", str(out), "--plot", str(png)]) == 0
    doc = json.loads(out.read_text())
    (var,) = doc["variants"]
    assert var["set"] == {"T_sl": 0.2}
    # (4.34): a lower static level moves both Hopf points to lower voltages
    nominal = [b["u"] for b in doc["bifurcations"] if b["type"] == "hopf"]
    lower = [b["u"] for b in var["diagram"]["bifurcations"] if b["type"] == "hopf"]
    assert all(x < y for x, y in zip(lower, nominal, strict=True))
    assert doc["map"]["name"] == "T_cl" and len(doc["map"]["hopf"]) >= 2 * 21
    assert png.stat().st_size > 20000
