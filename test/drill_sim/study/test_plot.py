"""study-plot: the region map, the trend and the Monte-Carlo histograms are written from
the table, and the intervals are those of the table's values."""

import numpy as np
import pytest

from drill_sim.cli import main
from drill_sim.study import store
from drill_sim.study.plot import intervals, plot_study
from drill_sim.study.runner import run_study
from drill_sim.study.spec import parse_spec

MAP = """
name: map
config: torsional
grid:
  - parameter: T_cl
    values: [0.03, 0.0473]
  - parameter: u
    range: [0.1, 2.0, 5]
task: {kind: quantity, quantities: [u_Ep, u_s1, u_s2]}
"""
SAMPLES = """
name: mc
config: torsional
samples: {n: 30, seed: 2, uniform: {b_l: [0.009, 0.012]}}
task: {kind: quantity, quantities: [u_s2, u_g2]}
"""


def test_the_region_map_has_the_classes_of_the_equilibria(tmp_path):
    run_study(parse_spec(MAP), tmp_path / "map", workers=0)
    rows = store.load(tmp_path / "map").to_pylist()
    assert len(rows) == 10
    # below u_Ep the rig is stuck, between u_s1 and u_s2 the equilibrium is unstable
    for r in rows:
        expect = ("stuck" if r["u"] <= r["u_Ep"] else
                  "unstable" if r["u_s1"] < r["u"] < r["u_s2"] else "stable")
        assert r["equilibrium"] == expect, r
    (path,) = plot_study(tmp_path / "map")
    assert path.name == "study.png" and path.stat().st_size > 10_000


def test_monte_carlo_intervals_are_the_table_s_and_the_cli_prints_them(tmp_path, capsys):
    run_study(parse_spec(SAMPLES), tmp_path / "mc", workers=0)
    x = np.array(store.load(tmp_path / "mc").column("u_g2").to_pylist())
    got = {row[0]: row for row in intervals(tmp_path / "mc")}
    name, n, mean, std, lo, hi = got["u_g2"]
    assert n == 30 and mean == pytest.approx(x.mean()) and std == pytest.approx(x.std(ddof=1))
    assert (lo, hi) == pytest.approx(tuple(np.percentile(x, [2.5, 97.5])))
    assert main(["study-plot", str(tmp_path / "mc"), "--output", str(tmp_path / "h.png")]) == 0
    out = capsys.readouterr().out
    assert "u_g2" in out and (tmp_path / "h.png").stat().st_size > 10_000


def test_study_plot_of_a_folder_without_a_study_is_one_line(tmp_path, capsys):
    assert main(["study-plot", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a study folder" in err[0]
