"""``drill-sim excitation``: writes the signal as a schedule CSV, refuses bad arguments
in one line."""

import numpy as np

from drill_sim.cli import main
from drill_sim.identification.excitation import validation
from drill_sim.model.inputs import read_schedule


def test_cli_writes_the_csv_and_refuses_bad_arguments(tmp_path, capsys):
    out = tmp_path / "v.csv"
    assert main(["excitation", "--kind", "validation", "--duration", "10", "--seed", "3",
                 "--output", str(out)]) == 0
    assert "persistently exciting of order" in capsys.readouterr().out
    sched = read_schedule(out)
    np.testing.assert_allclose(sched.u, validation(10.0, seed=3).u)
    assert main(["excitation", "--kind", "quasi-random", "--duration", "0",
                 "--output", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("drill-sim: error: --duration '0'") and err.count("\n") == 1
    assert main(["excitation", "--kind", "quasi-random", "--duration", "5", "--seed", "x",
                 "--output", str(out)]) == 2
    assert "--seed 'x': need a whole number >= 0" in capsys.readouterr().err
    assert main(["excitation", "--kind", "quasi-random", "--duration", "5",
                 "--output", str(tmp_path / "nope" / "q.csv")]) == 2
    assert "does not exist" in capsys.readouterr().err
