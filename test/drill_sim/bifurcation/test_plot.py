"""The diagram plot: panels, overlays of variants, experiment rows and the stability map."""

import pytest

from drill_sim.bifurcation.diagram import compute_diagram
from drill_sim.bifurcation.plot import _get, plot_diagram
from drill_sim.bifurcation.stability_map import stability_map


@pytest.fixture(scope="module")
def diagram(torsional_params):
    return compute_diagram(torsional_params, "u", (0.0, 5.0), periodic=False, n_samples=200)


def test_plot_with_variants_experiment_rows_and_map(diagram, torsional_params, tmp_path):
    from drill_sim.experiment.sweep import StepResult

    lower = compute_diagram(torsional_params.replace(T_sl=0.2), "u", (0.0, 5.0),
                            periodic=False, n_samples=200)
    rows = [StepResult(voltage=1.0, direction="up", cls="limit_cycle", omega_l_mean=2.0,
                       omega_l_max_mean=5.0, omega_l_min_mean=0.0, period=6.6),
            {"voltage": 4.5, "direction": "down", "class": "equilibrium",
             "omega_l_mean": 7.9, "omega_l_max_mean": 7.9, "omega_l_min_mean": 7.9,
             "period": float("nan")}]
    smap = stability_map(torsional_params, "T_cl", (0.04, 0.06), (0.0, 5.0), n_values=3,
                         n_u=21, n_samples=150)
    out = tmp_path / "d.png"
    plot_diagram(diagram, out, experiment_rows=rows, variants=[("T_sl=0.2", lower)],
                 stability=smap)
    assert out.stat().st_size > 20000


def test_plain_plot_and_row_access(diagram, tmp_path):
    out = tmp_path / "plain.png"
    plot_diagram(diagram, out)
    assert out.stat().st_size > 10000
    assert _get({"class": "stuck"}, "class") == "stuck"
    assert _get({"voltage": 1.0}, "period") != _get({"voltage": 1.0}, "period")   # nan
