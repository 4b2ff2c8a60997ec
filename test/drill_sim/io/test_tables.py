"""Claims about drill_sim.io.tables: the CSV written by ``drill-sim simulate`` reads back."""

import numpy as np
import pytest

from drill_sim.io.tables import read_csv, write_csv


def table(n=50):
    rng = np.random.default_rng(3)
    t = np.arange(n) / 100.0
    return {
        "t": t,
        "u": np.full(n, 5.0),
        "theta_u": np.cumsum(rng.normal(size=n)) * 1e3,
        "omega_l": rng.normal(size=n) * 1e-9,
        "alpha": -np.pi + t,
        "brake_force": -rng.random(n),
        "stick_upper": (rng.random(n) > 0.5).astype(int),
        "stick_lower": np.ones(n, dtype=bool).astype(int),
        "lateral_fixed": np.zeros(n, dtype=int),
    }


def test_write_then_read_returns_the_same_columns_in_order(tmp_path):
    cols = table()
    path = tmp_path / "run.csv"
    write_csv(path, cols)
    back = read_csv(path)
    assert list(back) == list(cols)
    for name, values in cols.items():
        np.testing.assert_allclose(back[name], values, rtol=1e-11, atol=0, err_msg=name)


def test_header_row_is_the_comma_separated_column_names(tmp_path):
    cols = table(3)
    path = tmp_path / "run.csv"
    write_csv(path, cols)
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(cols)
    assert len(lines) == 4


def test_flag_columns_are_written_as_integers(tmp_path):
    cols = table(5)
    path = tmp_path / "run.csv"
    write_csv(path, cols)
    rows = [line.split(",") for line in path.read_text().splitlines()[1:]]
    names = list(cols)
    for row in rows:
        for flag in ("stick_upper", "stick_lower", "lateral_fixed"):
            assert row[names.index(flag)] in ("0", "1")


def test_floats_keep_12_significant_digits(tmp_path):
    cols = {"t": np.array([1 / 3, 2 / 3 * 1e5, -1e-17])}
    path = tmp_path / "run.csv"
    write_csv(path, cols)
    np.testing.assert_allclose(read_csv(path)["t"], cols["t"], rtol=5e-12)


@pytest.mark.parametrize("n", [0, 1])
def test_zero_or_one_row_table_round_trips(tmp_path, n):
    cols = {"t": np.arange(n, dtype=float), "u": np.full(n, 2.0)}
    path = tmp_path / "run.csv"
    write_csv(path, cols)
    back = read_csv(path)
    assert list(back) == ["t", "u"]
    assert back["t"].shape == (n,) and back["u"].shape == (n,)
    np.testing.assert_array_equal(back["u"], cols["u"])


def test_a_table_is_written_as_numpy_savetxt_writes_it_and_reads_back(tmp_path):
    """write_csv formats blocks of rows at once: the bytes of np.savetxt (12 significant
    digits, integer flags), over more than one block, and read_csv gives the columns."""
    import io

    from drill_sim.io import tables

    rng = np.random.default_rng(5)
    n = tables._CSV_BLOCK_ROWS * 2 + 17
    cols = {"t": np.arange(n) / 1000.0, "omega_l": rng.normal(0, 5, n) * 10.0 ** rng.integers(
        -9, 9, n), "stick_lower": rng.random(n) < 0.5}
    cols["omega_l"][3] = np.nan
    path = tmp_path / "run.csv"
    tables.write_csv(path, cols)
    expected = io.StringIO()
    np.savetxt(expected, np.column_stack([np.asarray(v, float) for v in cols.values()]),
               delimiter=",", fmt=["%.12g", "%.12g", "%d"])
    assert path.read_text() == "t,omega_l,stick_lower\n" + expected.getvalue()
    back = tables.read_csv(path)
    np.testing.assert_allclose(back["omega_l"], cols["omega_l"], rtol=1e-11)
    np.testing.assert_array_equal(back["stick_lower"], cols["stick_lower"])
