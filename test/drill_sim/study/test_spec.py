"""The study spec: what a valid spec gives (axes, offsets, samples, task defaults), and
every bad spec ending in one line that names the key (in the library and at the CLI,
exit code 2)."""

import json
import subprocess
import sys

import numpy as np
import pytest
from error_contract import one_line_error

from drill_sim.model.parameters import load_parameters
from drill_sim.study.points import study_points
from drill_sim.study.spec import SpecError, load_spec, parse_spec

GRID = """
config: torsional
grid:
  - parameter: b_l
    values: [0.008, 0.0105]
  - name: dT_sl
    offset: [T_sl, T_cl]
    range: [-0.02, 0.02, 3]
task: {kind: equilibria, voltage_range: [0, 2]}
"""


def test_a_two_axis_grid_gives_its_points_in_row_major_order_with_offsets():
    spec = parse_spec(GRID)
    pts = study_points(spec)
    base = load_parameters("torsional")
    assert [p.id for p in pts] == list(range(6))
    assert [(p.values["b_l"], p.values["dT_sl"]) for p in pts] == \
        [(0.008, -0.02), (0.008, 0.0), (0.008, 0.02), (0.0105, -0.02), (0.0105, 0.0),
         (0.0105, 0.02)]
    # the offset axis moves both friction levels by the same amount (4.34)
    assert pts[2].changes == {"b_l": 0.008, "T_sl": base.T_sl + 0.02,
                              "T_cl": base.T_cl + 0.02}
    assert spec.task["labels"] == ["B", "C", "D", "E"] and spec.task["n_samples"] == 800


def test_the_digest_follows_what_matters_not_the_comments():
    a = parse_spec(GRID)
    assert parse_spec("# a comment\n" + GRID).digest() == a.digest()
    assert parse_spec(GRID.replace("0.0105", "0.011")).digest() != a.digest()


def _estimate(tmp_path, corr=((1.0, 0.5), (0.5, 1.0))):
    doc = {"parameters": {"T_sl": {"value": 0.28, "std_error": 0.01},
                          "b_l": {"value": 0.0105, "std_error": 0.001}},
           "correlation": [list(r) for r in corr]}
    (tmp_path / "est.json").write_text(json.dumps(doc))
    (tmp_path / "mc.yaml").write_text("""
config: torsional
samples:
  n: 4000
  seed: 3
  normal: {estimate: est.json}
  uniform: {T_cl: [0.04, 0.05]}
task: {kind: quantity, quantities: [u_Ep]}
""")
    return tmp_path / "mc.yaml"


def test_normal_samples_follow_the_estimate_and_repeat_with_the_seed(tmp_path):
    spec = load_spec(_estimate(tmp_path))
    pts = study_points(spec)
    x = np.array([[p.values["T_sl"], p.values["b_l"]] for p in pts])
    assert x.mean(axis=0) == pytest.approx([0.28, 0.0105], rel=2e-3)
    assert np.std(x[:, 0]) == pytest.approx(0.01, rel=0.05)
    assert np.corrcoef(x.T)[0, 1] == pytest.approx(0.5, abs=0.05)
    t_cl = np.array([p.values["T_cl"] for p in pts])
    assert t_cl.min() >= 0.04 and t_cl.max() <= 0.05
    again = study_points(load_spec(tmp_path / "mc.yaml"))
    assert [p.values for p in again] == [p.values for p in pts]


BAD = [
    ("grid: [{parameter: b_x, values: [1]}]", "grid[0].parameter: unknown parameter 'b_x'"),
    ("grid: [{parameter: b_l, range: [0.01, 0.01, 3]}]", "grid[0].range"),
    ("grid: [{parameter: b_l, range: [0.01, 0.02, 0]}]", "grid[0].range"),
    ("grid: [{parameter: b_l, values: []}]", "grid[0].values: empty list"),
    ("grid: [{parameter: b_l, values: [0.01], step: 2}]", "grid[0].step: unknown key"),
    ("grid: [{parameter: b_l, values: [-1.0]}]", "'b_l' = -1.0: must be >= 0"),
    ("grid: [{parameter: u, values: [1.0]}]", "task.kind = equilibria: the diagram varies"),
    ("grid: [{parameter: b_l, values: [0.01]}]\nsamples: {n: 3, seed: 1}", "grid / samples"),
    ("samples: {n: 3, seed: 1, normal: {parameters: [T_sl]}}", "samples.normal.estimate"),
    ("samples: {n: 3, seed: 1, normal: {estimate: nocov.json}}", "no covariance"),
    ("samples: {n: 3, normal: {estimate: nocov.json}}", "samples.seed: missing"),
    ("samples: {n: 3, seed: 1, uniform: {T_sl: [0.3, 0.2]}}", "samples.uniform.T_sl"),
    # refused before a point is made (a list of 1e9 values would not end)
    ("grid: [{parameter: b_l, range: [0.01, 0.02, 1000000000]}]",
     "grid[0].range[2] = 1000000000: more than the 1000000 points"),
    ("samples: {n: 1000000000, seed: 1, uniform: {T_sl: [0.2, 0.3]}}",
     "samples.n = 1000000000: more than the 1000000 points"),
]


@pytest.mark.parametrize("body, message", BAD)
def test_a_bad_spec_is_one_line_naming_the_key(tmp_path, body, message):
    (tmp_path / "nocov.json").write_text(json.dumps(
        {"parameters": {"T_sl": {"value": 0.28, "std_error": 0.01}}}))
    task = "task: {kind: equilibria, voltage_range: [0, 2]}"
    (tmp_path / "s.yaml").write_text(f"config: torsional\n{body}\n{task}\n")
    msg = one_line_error(SpecError, load_spec, tmp_path / "s.yaml")
    assert message in msg, msg


@pytest.mark.parametrize("task, message", [
    ("{kind: diagram}", "task.kind = 'diagram'"),
    ("{kind: equilibria, voltage_range: [2, 1]}", "task.voltage_range"),
    ("{kind: equilibria}", "task.voltage_range: missing"),
    ("{kind: steady_state}", "task.voltages: missing"),
    ("{kind: steady_state, voltages: [1], initial: [{omega_x: 1}]}",
     "task.initial[0].omega_x: unknown state"),
    ("{kind: quantity, quantities: [u_xx]}", "task.quantities[0] = 'u_xx'"),
    ("{kind: equilibria, voltage_range: [0, 1], colour: red}", "task.colour: unknown key"),
])
def test_a_bad_task_is_one_line_naming_the_key(task, message):
    text = f"config: torsional\ngrid: [{{parameter: b_l, values: [0.01]}}]\ntask: {task}\n"
    assert message in one_line_error(SpecError, parse_spec, text)


def test_the_cli_reports_a_bad_spec_in_one_line_with_exit_code_2(tmp_path):
    (tmp_path / "s.yaml").write_text("config: torsional\ngrid: [{parameter: T_xx, values: "
                                     "[1]}]\ntask: {kind: quantity}\n")
    proc = subprocess.run([sys.executable, "-m", "drill_sim", "study", str(tmp_path / "s.yaml"),
                           "--output", str(tmp_path / "out")], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "grid[0].parameter: unknown parameter 'T_xx'" in lines[0], \
        proc.stderr
    assert not (tmp_path / "out").exists()


def test_the_shipped_specs_are_valid():
    from drill_sim.model.parameters import config_dir

    specs = sorted((config_dir() / "studies").glob("*.yaml"))
    assert len(specs) >= 5
    for path in specs:
        spec = load_spec(path)
        assert study_points(spec), path
