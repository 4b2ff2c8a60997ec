"""Running a study: the same table (same values, one row per point, sorted by point)
computed in this process, on an embedded LocalCluster of two workers, and on an
external scheduler with two worker processes started here (127.0.0.1 only); a worker
killed by PID in the middle, a SIGINT to the study's process followed by --resume, and
a failing point do not change it (the failing point is a row with its error)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from drill_sim.study import store
from drill_sim.study.runner import run_study
from drill_sim.study.spec import parse_spec

ROOT = Path(__file__).resolve().parents[3]
DASK = Path(sys.executable).parent / "dask"
SPEC = """
name: small
config: torsional
grid:
  - parameter: b_l
    values: [0.008, 0.0105, 0.014]
  - name: dT_sl
    offset: [T_sl, T_cl]
    values: [-0.02, 0.0, 0.02, 0.03]
task: {kind: equilibria, voltage_range: [0.0, 2.5], n_samples: 300}
"""


def env() -> dict:
    e = {k: v for k, v in os.environ.items()
         if k not in ("_ROS_WHEELS_BOOTSTRAP_COMPLETE", "LD_LIBRARY_PATH")}
    e["PYTHONPATH"] = str(ROOT)
    e["OMP_NUM_THREADS"] = "1"
    return e


def table(folder: Path):
    return pq.read_table(folder / "results.parquet")


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("spec") / "small.yaml"
    path.write_text(SPEC)
    return path


@pytest.fixture(scope="module")
def serial(spec_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "out"
    res = run_study(parse_spec(SPEC), out, workers=0)
    assert res.total == res.computed == 12 and res.failed == 0
    return table(out)


def _wait(predicate, timeout: float, what: str):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


class Cluster:
    """A scheduler and two single-threaded worker processes (no nanny: the PID is the
    worker's), all on 127.0.0.1, killed by PID at the end."""

    def __init__(self, folder: Path):
        self.procs: list[subprocess.Popen] = []
        try:
            self._start_all(folder)
        except BaseException:   # a half-started cluster is killed too
            self.close()
            raise

    def _start_all(self, folder: Path) -> None:
        sched_file = folder / "scheduler.json"
        self.scheduler = self._start([str(DASK), "scheduler", "--host", "127.0.0.1",
                                      "--port", "0", "--no-dashboard", "--scheduler-file",
                                      str(sched_file)], folder / "scheduler.log")
        self.address = _wait(lambda: sched_file.exists() and
                             json.loads(sched_file.read_text() or "{}").get("address"),
                             300, "the scheduler file")
        self.workers = [self._start([str(DASK), "worker", self.address, "--nthreads", "1",
                                     "--no-nanny", "--host", "127.0.0.1", "--no-dashboard",
                                     "--name", f"w{i}"], folder / f"worker{i}.log")
                        for i in range(2)]
        from distributed import Client

        # generous: on the shared 2-core machine a worker process took minutes to start
        with Client(self.address, timeout="120s") as c:
            c.wait_for_workers(2, timeout=600)

    def _start(self, cmd, log: Path) -> subprocess.Popen:
        p = subprocess.Popen(cmd, env=env(), stdout=subprocess.DEVNULL,
                             stderr=log.open("w"))
        self.procs.append(p)
        return p

    def close(self) -> None:
        for p in reversed(self.procs):
            if p.poll() is None:
                p.kill()
            p.wait(timeout=30)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    c = Cluster(tmp_path_factory.mktemp("cluster"))
    yield c
    c.close()


def test_a_local_cluster_of_two_workers_gives_the_serial_table(serial, tmp_path):
    res = run_study(parse_spec(SPEC), tmp_path / "out", workers=2)
    assert res.computed == 12
    assert table(tmp_path / "out").equals(serial)
    assert table(tmp_path / "out").column("point").to_pylist() == list(range(12))
    # nothing but the table and its companions is left: the parts are folded in
    assert not list((tmp_path / "out" / "parts").iterdir())
    info = store.about(tmp_path / "out")
    assert info["n_points"] == 12 and info["version"] == store.package_version()


def test_an_external_scheduler_gives_the_serial_table(serial, cluster, spec_file, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "drill_sim", "study", str(spec_file),
                           "--output", str(tmp_path / "out"), "--scheduler", cluster.address],
                          env=env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "12 points, 12 computed now, 0 failed" in proc.stdout
    assert table(tmp_path / "out").equals(serial)


def test_a_worker_killed_mid_study_loses_no_point_and_repeats_none(serial, spec_file,
                                                                  tmp_path):
    c = Cluster(tmp_path)
    try:
        out = tmp_path / "out"
        proc = subprocess.Popen([sys.executable, "-m", "drill_sim", "study", str(spec_file),
                                 "--output", str(out), "--scheduler", c.address, "--quiet"],
                                env=env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        _wait(lambda: any((out / "parts").glob("part-*.parquet")), 600,
              "the first finished points")
        os.kill(c.workers[0].pid, signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=300)
        assert proc.returncode == 0, stderr
        assert c.workers[0].wait(timeout=30) == -signal.SIGKILL
        t = table(out)
        assert t.column("point").to_pylist() == list(range(12))
        assert t.equals(serial)
    finally:
        c.close()


@pytest.mark.parametrize("where", ["in-process", "scheduler"])
def test_ctrl_c_then_resume_gives_the_serial_table(serial, cluster, spec_file, tmp_path,
                                                   where):
    out = tmp_path / "out"
    how = ["--workers", "0"] if where == "in-process" else ["--scheduler", cluster.address]
    proc = subprocess.Popen([sys.executable, "-m", "drill_sim", "study", str(spec_file),
                             "--output", str(out), "--quiet", *how], env=env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait(lambda: any((out / "parts").glob("part-*.parquet")), 600,
          "the first finished points")
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    saved = store.done_ids(out)
    if proc.returncode == 0:      # the last points finished before the signal arrived
        pytest.skip("the study ended before the SIGINT")
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr and "--resume" in stderr
    assert 0 < len(saved) < 12
    # without --resume the folder is refused; with it only the missing points run
    again = subprocess.run([sys.executable, "-m", "drill_sim", "study", str(spec_file),
                            "--output", str(out), "--workers", "0"], env=env(),
                           capture_output=True, text=True, timeout=120)
    assert again.returncode == 2 and "--resume" in again.stderr
    res = run_study(parse_spec(SPEC), out, resume=True, workers=0)
    assert res.computed == 12 - len(saved)
    assert table(out).equals(serial)


def test_resume_of_a_finished_study_computes_nothing_and_another_spec_is_refused(tmp_path):
    spec = parse_spec(SPEC)
    run_study(spec, tmp_path / "out", workers=0)
    before = table(tmp_path / "out")
    assert run_study(spec, tmp_path / "out", resume=True, workers=0).computed == 0
    assert table(tmp_path / "out").equals(before)
    other = parse_spec(SPEC.replace("0.014", "0.015"))
    with pytest.raises(store.StoreError, match="another spec"):
        run_study(other, tmp_path / "out", resume=True, workers=0)


def test_a_failing_point_is_a_row_with_its_error_and_the_study_goes_on(tmp_path):
    # each value is valid alone; T_sl = 0.2 with T_cl = 0.25 is not (T_cl > T_sl)
    spec = parse_spec("""
config: torsional
grid:
  - parameter: T_sl
    values: [0.2, 0.3]
  - parameter: T_cl
    values: [0.04, 0.25]
task: {kind: quantity, quantities: [u_Ep, u_g2], voltages: [1.0]}
""")
    res = run_study(spec, tmp_path / "out", workers=0)
    assert (res.total, res.computed, res.failed) == (4, 4, 1)
    rows = table(tmp_path / "out").to_pylist()
    bad = [r for r in rows if r["error"]]
    assert [(r["T_sl"], r["T_cl"]) for r in bad] == [(0.2, 0.25)]
    assert "T_cl" in bad[0]["error"] and bad[0]["u_Ep"] is None
    good = [r for r in rows if not r["error"]]
    assert all(r["u_Ep"] > 0 and r["equilibrium"] in ("stable", "unstable") for r in good)
