"""The main job: both configurations at a few voltages, CSVs, plots and a summary."""

import csv

from drill_sim.cli.demo import DEMO_VOLTAGES, run_demo


def test_demo_writes_a_csv_and_a_plot_per_run_and_classes_them(tmp_path, capsys):
    assert run_demo(str(tmp_path / "demo"), duration=60.0) == 0
    out = tmp_path / "demo"
    for config in ("torsional", "full"):
        for u in DEMO_VOLTAGES:
            assert (out / f"{config}_{u:.1f}V.csv").stat().st_size > 0
            assert (out / f"{config}_{u:.1f}V.png").read_bytes()[:4] == b"\x89PNG"
    with (out / "summary.csv").open() as fh:
        rows = {(r["config"], float(r["voltage"])): r["class"] for r in csv.DictReader(fh)}
    for config in ("torsional", "full"):
        assert rows[(config, 0.1)] == "stuck"               # below u_Ep (4.7)
        assert rows[(config, 1.0)] == "limit_cycle"
        assert rows[(config, 3.0)] == "limit_cycle"         # from rest: stick-slip
        assert rows[(config, 5.0)] == "equilibrium"         # above fold E
    assert str(out.resolve()) in capsys.readouterr().out
