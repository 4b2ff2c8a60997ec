"""``pip install`` of the project into a fresh venv without any ROS wheel: the drill-sim
commands that need no ROS work there (simulate, bifurcation, excitation, estimate), the
sample bags read, and no ROS package is installed or imported."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
#: not part of a source copy: the venv, git, caches and build output
NOT_SOURCE = (".venv", ".git", "__pycache__", "*.egg-info", "build", "install", "log", "out",
              ".pytest_cache", ".ruff_cache", ".grimp_cache", ".import_linter_cache")


def clean_env() -> dict:
    """The environment without the ROS wheels' bootstrap variables (they would point the
    new venv's python at another venv's libraries) and without PYTHONPATH (so that the
    commands run the installed copy, not this checkout)."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("_ROS_WHEELS_BOOTSTRAP_COMPLETE", "LD_LIBRARY_PATH", "PYTHONPATH")}
    env["MPLBACKEND"] = "Agg"
    return env


def run(cmd, cwd, timeout=300) -> str:
    proc = subprocess.run([str(c) for c in cmd], cwd=cwd, env=clean_env(),
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{cmd}:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}"
    return proc.stdout


@pytest.mark.slow      # bench/slow_checks.sh: 107 s, most of it pip installing numpy ... numba
def test_pip_install_without_ros_runs_simulate_bifurcation_and_estimate(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(*NOT_SOURCE))
    run([sys.executable, "-m", "venv", tmp_path / "venv"], tmp_path)
    bin_ = tmp_path / "venv" / "bin"
    run([bin_ / "python", "-m", "pip", "install", "--quiet", src], tmp_path, timeout=600)
    frozen = run([bin_ / "python", "-m", "pip", "list", "--format=freeze"], tmp_path).lower()
    assert "drill-rig==" in frozen or "drill_rig==" in frozen
    assert not [line for line in frozen.split() if line.startswith(("ros-", "rclpy"))], frozen

    work = tmp_path / "work"
    work.mkdir()
    drill_sim = bin_ / "drill-sim"
    out = run([drill_sim, "simulate", "--config", "torsional", "--voltage", "3",
               "--duration", "5", "--output", "X.csv"], work)
    assert "wrote X.csv (501 rows" in out
    out = run([drill_sim, "bifurcation", "--config", "torsional", "--range", "0", "5",
               "--equilibria-only", "--json", "X.json"], work)
    assert "hopf subcritical at u = 0.1848766 V" in out and (work / "X.json").exists()
    # a record of the upper disc alone (string disconnected) under a quasi-random voltage,
    # then the upper stage of the estimation from a start 4 % off in k_m
    run([drill_sim, "excitation", "--kind", "quasi-random", "--duration", "10", "--seed", "1",
         "--output", "q.csv"], work)
    run([drill_sim, "simulate", "--config", "torsional", "--set", "k_theta=1e-9",
         "--schedule", "q.csv", "--duration", "10", "--sensors", "--rate", "1000",
         "--output", "upper.csv"], work)
    run([drill_sim, "estimate", "--csv", "upper.csv", "--config", "torsional", "--stage",
         "upper", "--set", "k_m=4.5", "--set", "dT_su=0", "--output", "fit.yaml"], work)
    fitted = yaml.safe_load((work / "fit.yaml").read_text())["/**"]["ros__parameters"]
    assert fitted["k_m"] == pytest.approx(4.3228, rel=0.01)

    # the installed core reads a sample bag (rosbags, mcap) and imports no ROS package
    out = run([bin_ / "python", "-c",
               "import sys; from drill_sim.io.bags import read_record; "
               f"r = read_record({str(ROOT / 'bags' / 'torsional_3V')!r}); "
               "print(r.t.size, sorted(m for m in sys.modules "
               "if m.split('.')[0] in ('rclpy', 'std_msgs', 'drill_rig')))"], work)
    assert out.split()[0] == "7858" and out.strip().endswith("[]"), out
