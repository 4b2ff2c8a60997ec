"""Run a study: the points that are not done yet, in this process or on Dask.

``workers=0`` computes the points here, one after the other. Otherwise the points go to
a Dask cluster (``dask.distributed``): an embedded ``LocalCluster`` of ``workers``
single-threaded worker processes listening on 127.0.0.1 (default: one per core), or
the running scheduler at ``scheduler`` (``tcp://HOST:PORT``, started by ``dask
scheduler``/``dask worker``, dask-jobqueue, ...). Each point is one task,
:func:`drill_sim.study.tasks.run_point`: if a worker dies, the scheduler runs its
points again elsewhere.

Results are written as they arrive (:mod:`drill_sim.study.store`): each batch of
finished points becomes a part file at once, so an interrupted study (Ctrl-C, a killed
client) loses only the points in flight, and ``resume=True`` computes only the missing
ones. At the end the parts are folded into the sorted table ``results.parquet``.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path

from drill_sim.study import store
from drill_sim.study.points import Point, study_points
from drill_sim.study.spec import StudySpec
from drill_sim.study.tasks import BOOK_COLUMNS, columns, prepare_worker, run_point


@dataclass
class Progress:
    """What the progress callback sees after each batch."""

    total: int          #: points of the study
    done: int           #: points with a row (this run and before)
    failed: int         #: of those, rows with an error
    computed: int       #: points computed in this run
    todo: int           #: points this run set out to compute
    elapsed: float      #: seconds since this run started

    @property
    def eta(self) -> float | None:
        """Seconds left at this run's rate so far (None before the first point)."""
        if self.computed == 0 or self.elapsed <= 0:
            return None
        return (self.todo - self.computed) * self.elapsed / self.computed


@dataclass
class StudyRun:
    """What :func:`run_study` did: the points, how many it computed and how many are
    failed, the table's path."""

    total: int
    computed: int
    failed: int
    table: Path
    seconds: float


@contextmanager
def _sigint_deferred():
    """Hold a SIGINT (Ctrl-C) until the block is done, then raise KeyboardInterrupt:
    a part being written is written whole (in the main thread; elsewhere Python
    delivers no signal anyway)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    old = signal.signal(signal.SIGINT, lambda sig, frame: caught.append(sig))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
        if caught:
            raise KeyboardInterrupt


def table_columns(spec: StudySpec, points: list[Point]) -> dict[str, str]:
    """point, what is varied, the task's columns, error (with types)."""
    varied = {k: ("str" if isinstance(v, str) else "float")
              for k, v in (points[0].values.items() if points else ())}
    return {"point": BOOK_COLUMNS["point"], **varied, **columns(spec.task),
            "error": BOOK_COLUMNS["error"]}


def _local_cluster(workers: int):
    from distributed import LocalCluster

    # one single-threaded process per worker: the points are CPU-bound Python; numpy
    # threads inside them would only compete with the other workers
    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                        host="127.0.0.1", dashboard_address="127.0.0.1:0", scheduler_port=0,
                        silence_logs=40, env={"OMP_NUM_THREADS": "1",
                                              "OPENBLAS_NUM_THREADS": "1",
                                              "MKL_NUM_THREADS": "1"})


def _check_versions(client) -> None:
    """Workers with another drill_sim give another table: refuse them."""
    mine = store.package_version()
    try:
        theirs = client.run(store.package_version)
    except (ImportError, AttributeError) as exc:
        raise store.StoreError(f"the workers cannot run drill_sim ({type(exc).__name__}: "
                               f"{exc}): install the package on them (docs/studies.md)") \
            from None
    bad = {w: v for w, v in theirs.items() if v != mine}
    if bad:
        w, v = next(iter(bad.items()))
        raise store.StoreError(f"worker {w} runs drill_sim {v}, this client {mine}: "
                               "install the same commit on the workers (docs/studies.md)")


def run_study(spec: StudySpec, output: str | Path, *, resume: bool = False,
              workers: int | None = None, scheduler: str | None = None,
              progress: Callable[[Progress], None] | None = None,
              client=None) -> StudyRun:
    """Compute the study's missing points into ``output`` (module doc).

    ``workers``: 0 = this process, N = a LocalCluster of N workers (None: one per
    core); ``scheduler``: a running scheduler's address instead; ``client``: a
    ``distributed.Client`` to use as it is (tests, notebooks). KeyboardInterrupt is
    re-raised after the finished points are written."""
    out = Path(output)
    t0 = time.perf_counter()
    points = study_points(spec)
    cols = table_columns(spec, points)
    store.prepare(out, spec.text, spec.digest(), cols, len(points), resume,
                  about={"name": spec.name, "kind": spec.task["kind"],
                         "mode": "grid" if spec.grid else "samples",
                         "varied": list(points[0].values) if points else [],
                         "labels": spec.task.get("labels", []),
                         "markers": spec.task.get("markers",
                                                  spec.task.get("quantities", []))})
    done = store.done_ids(out)
    todo = [p for p in points if p.id not in done]
    base = spec.base.as_dict()
    failed = sum(1 for r in store.load(out, cols).column("error").to_pylist() if r) \
        if done else 0
    state = Progress(len(points), len(done & {p.id for p in points}), failed, 0, len(todo),
                     0.0)
    report = progress or (lambda p: None)

    def absorb(records: list[dict]) -> None:
        fresh = [r for r in records if r["point"] not in done]
        if not fresh:
            return
        with _sigint_deferred():
            store.write_part(out, fresh, cols)
            done.update(r["point"] for r in fresh)
            state.done += len(fresh)
            state.computed += len(fresh)
            state.failed += sum(1 for r in fresh if r["error"])
            state.elapsed = time.perf_counter() - t0
        report(state)

    report(state)
    if todo:
        if workers == 0 and scheduler is None and client is None:
            for p in todo:
                absorb([run_point(spec.task, base, p)])
        else:
            _run_dask(spec, base, todo, absorb, workers, scheduler, client,
                      spec.digest()[:10])
    with _sigint_deferred():
        table = store.compact(out)
    n_failed = sum(1 for e in table.column("error").to_pylist() if e)
    return StudyRun(len(points), state.computed, n_failed, out / store.RESULTS,
                    time.perf_counter() - t0)


def _lost(point: Point, exc: BaseException) -> dict:
    """The row of a point whose task never returned (e.g. it killed every worker it
    ran on: Dask's KilledWorker)."""
    text = " ".join(str(exc).split())
    return {"point": point.id, **point.values, "error": f"{type(exc).__name__}: {text}",
            "_seconds": float("nan")}


#: Dask's TCP timeouts for a study: the default 30 s breaks the client's connection on a
#: machine so loaded that the scheduler's thread waits that long for the CPU (seen here
#: at a load average of 24 on 2 cores); a study's messages are few and small
DASK_CONFIG = {"distributed.comm.timeouts.tcp": "300s",
               "distributed.comm.timeouts.connect": "60s"}


def _run_dask(*args) -> None:
    import dask
    import distributed  # noqa: F401  (first: it adds its defaults to dask.config, which
    #                    the set() below must restore, not drop, when it ends)

    with dask.config.set(DASK_CONFIG):
        _run_dask_configured(*args)


def _run_dask_configured(spec, base, todo, absorb, workers, scheduler, client, tag) -> None:
    from distributed import Client, as_completed

    cluster = own = None
    try:
        if client is None:
            if scheduler:
                try:
                    own = Client(scheduler, timeout="20s")
                except OSError as exc:
                    raise store.StoreError(f"--scheduler {scheduler}: cannot connect "
                                           f"({' '.join(str(exc).split())})") from None
            else:
                cluster = _local_cluster(workers or os.cpu_count() or 1)
                own = Client(cluster)
            client = own
        _check_versions(client)
        # each worker imports the task's modules and loads the kernel before its first
        # point (not inside it: the points' times are the computation's)
        client.run(prepare_worker, spec.task)
        # the key names the spec and the point: the same point is the same task
        futures = {client.submit(run_point, spec.task, base, p, key=f"point-{tag}-{p.id}",
                                 pure=False, retries=2): p for p in todo}
        try:
            for batch in as_completed(futures, with_results=True,
                                      raise_errors=False).batches():
                rows = []
                for f, rec in batch:
                    if isinstance(rec, dict):
                        rows.append(rec)
                    elif f.status == "error":       # KilledWorker: the point's own fault
                        rows.append(_lost(futures[f], rec))
                    else:                            # cancelled: the connection is gone
                        absorb(rows)
                        raise OSError(f"{f.key} {f.status}: {rec}")
                absorb(rows)
        except OSError as exc:      # the scheduler connection broke (CommClosedError, ...)
            raise store.StoreError(f"lost the Dask scheduler ({type(exc).__name__}: "
                                   f"{' '.join(str(exc).split())}); the finished points "
                                   "are saved: --resume computes the rest") from None
        finally:
            with suppress(Exception):   # cancelling may fail on a broken connection
                client.cancel(list(futures))
    finally:
        # every finished point is written by now: a cluster that fails to shut down
        # cleanly (a timeout on a loaded machine) must not fail the study
        for closing in (own, cluster):
            if closing is not None:
                with suppress(Exception):
                    closing.close()


__all__ = ["Progress", "StudyRun", "run_study", "table_columns"]
