"""The output folder of a study: what is written as points finish, and the final table.

    DIR/spec.yaml          the spec as written
    DIR/study.json         the spec's digest, the package version, the columns, the
                           number of points
    DIR/parts/*.parquet    one part per batch of finished points (written to a
                           temporary name and renamed: a part is whole or absent)
    DIR/results.parquet    the table: one row per point, sorted by point id (written
                           by :func:`compact`, which folds the parts into it)
    DIR/timings.parquet    point, seconds (wall time of each computation)

A point is done when its row is in results.parquet or in a part; a row seen twice (a
point Dask ran twice, or a part left next to the table it was folded into) is kept
once, so the table does not depend on how the study was interrupted and resumed.
"""

from __future__ import annotations

import json
import math
import os
import uuid
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

TYPES = {"float": pa.float64(), "int": pa.int64(), "str": pa.string()}
RESULTS = "results.parquet"
TIMINGS = "timings.parquet"
PARTS = "parts"


class StoreError(ValueError):
    """The output folder cannot hold this study (the message says why)."""


def package_version() -> str:
    """The installed drill_rig version and a hash of the drill_sim sources, e.g.
    ``0.1.0+src.3f2a9c01d4e5``: two processes with the same string compute the same
    table (the version alone does not change with every commit)."""
    import hashlib

    import drill_sim

    try:
        from importlib.metadata import version

        v = version("drill_rig")
    except Exception:    # not installed: running from a checkout
        v = "unknown"
    h = hashlib.sha256()
    root = Path(drill_sim.__file__).parent
    for f in sorted(root.rglob("*.py")):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return f"{v}+src.{h.hexdigest()[:12]}"


def schema(columns: dict[str, str]) -> pa.Schema:
    return pa.schema([(name, TYPES[kind]) for name, kind in columns.items()])


def prepare(out: Path, spec_text: str, digest: str, columns: dict[str, str], n_points: int,
            resume: bool, about: dict | None = None) -> None:
    """Create the folder (or check that a resumed one belongs to this spec)."""
    meta = out / "study.json"
    if meta.exists():
        try:
            old = json.loads(meta.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise StoreError(f"{meta}: unreadable ({exc})") from None
        if old.get("digest") != digest:
            raise StoreError(f"{out} holds a study of another spec (digest "
                             f"{str(old.get('digest'))[:12]}): use another --output")
        if not resume:
            raise StoreError(f"{out} holds this study already: --resume to compute what is "
                             "missing, or another --output")
        return
    if out.exists() and any(out.iterdir()) and not resume:
        raise StoreError(f"{out} exists and is not empty: use another --output")
    (out / PARTS).mkdir(parents=True, exist_ok=True)
    (out / "spec.yaml").write_text(spec_text)
    _atomic_text(meta, json.dumps({"digest": digest, "version": package_version(),
                                   "columns": columns, "n_points": n_points,
                                   **(about or {})}, indent=1))


def about(out: Path) -> dict:
    """study.json: digest, version, columns, n_points, and what the plots need (name,
    kind, varied, mode)."""
    try:
        return json.loads((Path(out) / "study.json").read_text())
    except OSError as exc:
        raise StoreError(f"{out}: not a study folder (study.json: {exc.strerror})") from None


def _atomic_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _write_table(table: pa.Table, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    pq.write_table(table, tmp)
    with open(tmp, "rb") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _null(value):
    """NaN (a point not found, a quantity undefined) is stored as null: rows then
    compare equal when they are (NaN != NaN)."""
    return None if isinstance(value, float) and math.isnan(value) else value


def write_part(out: Path, records: list[dict], columns: dict[str, str]) -> Path:
    """Write finished points' records (with their ``_seconds``) as one part; NaN
    as null (:func:`_null`)."""
    sch = schema(columns | {"_seconds": "float"})
    table = pa.Table.from_pylist([{k: _null(r.get(k)) for k in sch.names} for r in records],
                                 schema=sch)
    path = out / PARTS / f"part-{min(r['point'] for r in records):08d}-" \
                         f"{uuid.uuid4().hex[:8]}.parquet"
    _write_table(table, path)
    return path


def _tables(out: Path) -> list[tuple[Path, pa.Table]]:
    paths = sorted((out / PARTS).glob("part-*.parquet")) if (out / PARTS).is_dir() else []
    if (out / RESULTS).exists():
        paths.insert(0, out / RESULTS)
    return [(p, pq.read_table(p)) for p in paths]


def load(out: Path, columns: dict[str, str] | None = None) -> pa.Table:
    """Everything done so far: one row per point (the first seen), sorted by point,
    with ``_seconds`` where the parts or timings know it."""
    tables = [t for _, t in _tables(out)]
    if columns is None:
        columns = json.loads((out / "study.json").read_text())["columns"]
    sch = schema(columns)
    if not tables:
        return sch.empty_table()
    seen: set[int] = set()
    rows = []
    for t in tables:
        for r in t.select([n for n in sch.names if n in t.column_names]).to_pylist():
            if r["point"] not in seen:
                seen.add(r["point"])
                rows.append(r)
    rows.sort(key=lambda r: r["point"])
    return pa.Table.from_pylist(rows, schema=sch)


def done_ids(out: Path) -> set[int]:
    ids: set[int] = set()
    for _, t in _tables(out):
        ids.update(t.column("point").to_pylist())
    return ids


def timings(out: Path) -> dict[int, float]:
    """point -> wall seconds of its computation (from the parts and timings.parquet)."""
    res: dict[int, float] = {}
    paths = [out / TIMINGS] if (out / TIMINGS).exists() else []
    paths += sorted((out / PARTS).glob("part-*.parquet")) if (out / PARTS).is_dir() else []
    for p in paths:
        t = pq.read_table(p, columns=["point", "_seconds"])
        for i, s in zip(t.column("point").to_pylist(), t.column("_seconds").to_pylist(),
                        strict=True):
            res.setdefault(i, s)
    return res


def compact(out: Path) -> pa.Table:
    """Fold the parts into results.parquet (and their times into timings.parquet),
    then remove them; a crash in between leaves rows twice, which :func:`load` drops."""
    table = load(out)
    times = timings(out)
    _write_table(table, out / RESULTS)
    pts = sorted(times)
    _write_table(pa.table({"point": pa.array(pts, pa.int64()),
                           "_seconds": pa.array([times[i] for i in pts], pa.float64())}),
                 out / TIMINGS)
    for p in (out / PARTS).glob("part-*.parquet"):
        p.unlink()
    return table


__all__ = ["StoreError", "prepare", "write_part", "load", "done_ids", "timings", "compact",
           "package_version", "about", "RESULTS"]
