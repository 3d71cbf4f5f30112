"""A sweep's files: one record (JSON) and NPZ per run, and the summary table.

Every file is written to a temporary name and moved into place
(:class:`ptczd_cosim.study.RunStore`), the JSON last, so a run counts as done exactly when its
JSON exists with its run id.
"""

from __future__ import annotations

import csv
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from ..study import RunStore
from .runs import RUN_FORMAT, RunSpec
from .spec import METRICS, SweepSpec

__all__ = ["run_store", "store_record", "read_records", "write_summary"]


def run_store(out: str | Path) -> RunStore:
    """The store of a sweep's run files, ``<out>/runs/``."""
    return RunStore(Path(out) / "runs", id_field="run_id", npz_field="npz")


def store_record(out: Path, run: RunSpec, res: Mapping[str, object]) -> dict:
    """Write a run's files (NPZ first, JSON last, each atomically); returns the JSON record."""
    store = run_store(out)
    result = res.get("result")
    npz = None if result is None else store.path(run.run_id, "npz").name
    rec = {
        "format": RUN_FORMAT,
        "run_id": run.run_id,
        "index": run.index,
        "system": run.system,
        "swept": dict(run.swept),
        "parameters": dict(run.parameters),
        "stop_time": run.stop_time,
        "status": res["status"],
        "error": res["error"],
        "metrics": res["metrics"],
        "npz": npz,
        "seconds": res.get("seconds"),
        "pid": res.get("pid"),
        "worker_runs": res.get("worker_runs"),
    }
    return store.save(run.run_id, rec, None if result is None else result.to_npz)


def read_records(out: str | Path, runs: Iterable[RunSpec]) -> list[dict | None]:
    """The stored record of each run (None where a run is not done)."""
    store = run_store(out)
    return [store.load(r.run_id, r.run_id) for r in runs]


def write_summary(
    out: Path, spec: SweepSpec, runs: Sequence[RunSpec], records: Sequence[dict | None]
) -> Path:
    cols = ["index", "run_id", *spec.swept, "status", *METRICS, "error"]
    rows = []
    for run, rec in zip(runs, records, strict=True):
        row: dict[str, object] = {"index": run.index, "run_id": run.run_id, **run.swept}
        if rec is None:
            row.update(status="pending", error="")
        else:
            first_line = (rec["error"] or "").partition("\n")[0]
            row.update(status=rec["status"], error=first_line)
            row.update(rec["metrics"] or {})
        rows.append(row)

    def write_csv(p: Path) -> None:
        with open(p, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(cols)
            for row in rows:
                w.writerow(
                    [
                        repr(v) if isinstance(v, float) else ("" if v is None else v)
                        for v in (row.get(c) for c in cols)
                    ]
                )

    """Write ``<out>/summary.csv`` (and ``summary.parquet`` with pyarrow): every run with its
    swept values, status and metrics; returns the CSV's path."""
    from .._io import atomic_write

    path = out / "summary.csv"
    atomic_write(path, write_csv)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return path
    table = pa.table({c: [row.get(c) for row in rows] for c in cols})
    atomic_write(out / "summary.parquet", lambda p: pq.write_table(table, p))
    return path
