"""Results of a campaign directory.

* ``campaign.json``: the spec's name, digest and case count (``--resume`` checks the digest);
* ``cases/<case_id>.json``: one file per finished case, written atomically (temporary file and
  rename) by the driver as the result arrives; the first result of a case id is kept, any
  other (a case re-run after its worker was lost) is ignored. ``--resume`` runs only the
  cases without a file;
* ``results.parquet``, ``results.csv``: one row per case in the spec's case order;
* ``summary.json``: counts, completed fraction per config, failure reasons, timings.

Floats are stored exactly (JSON and CSV with Python's round-trip ``repr``), so the tables
of the same spec are equal bit for bit whatever the backend, except ``wall_time_s``.
"""

from __future__ import annotations

import csv
import json
import math
import os
import tempfile
from collections import Counter
from pathlib import Path

from .runner import DETERMINISTIC_EXCLUDE, ROW_FIELDS

__all__ = ["CaseStore", "write_tables", "summarise", "read_table", "StoreError"]


class StoreError(ValueError):
    """The output directory belongs to another campaign (one-line message)."""


def _atomic_write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


class CaseStore:
    def __init__(self, out):
        self.out = Path(out)
        self.cases_dir = self.out / "cases"
        self.duplicates = 0

    def open(self, name: str, digest: str, n_cases: int, resume: bool) -> set[str]:
        """Create or reopen the directory; the ids that already have a result."""
        meta_path = self.out / "campaign.json"
        if meta_path.exists():
            meta = json.loads(meta_path.read_text())
            if not resume:
                raise StoreError(f"{self.out} already holds campaign {meta.get('name')!r}: "
                                 "use --resume to finish it, or another --out")
            if meta.get("digest") != digest:
                raise StoreError(f"{self.out}: --resume with a different spec (campaign "
                                 f"{meta.get('name')!r}, digest {meta.get('digest')} != "
                                 f"{digest})")
        elif self.cases_dir.exists() and any(self.cases_dir.iterdir()):
            raise StoreError(f"{self.out}/cases exists without campaign.json")
        self.cases_dir.mkdir(parents=True, exist_ok=True)
        _atomic_write(meta_path, json.dumps({"name": name, "digest": digest,
                                             "cases": n_cases}, indent=2))
        return self.done_ids()

    def done_ids(self) -> set[str]:
        return {p.stem for p in self.cases_dir.glob("*.json")}

    def put(self, row: dict) -> bool:
        """Store a finished case; False (and nothing written) if it already has a result."""
        path = self.cases_dir / f"{row['case_id']}.json"
        if path.exists():
            self.duplicates += 1
            return False
        _atomic_write(path, json.dumps(row))
        return True

    def load(self, cases: list[dict]) -> list[dict]:
        """The rows of ``cases`` (in their order); missing ones are left out."""
        rows = []
        for c in cases:
            path = self.cases_dir / f"{c['case_id']}.json"
            if path.exists():
                rows.append(json.loads(path.read_text()))
        return rows


def _csv_value(v):
    if isinstance(v, float):
        return repr(v)
    return v


def write_tables(rows: list[dict], out) -> None:
    """``results.parquet`` and ``results.csv`` (columns :data:`ROW_FIELDS`)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = Path(out)
    types = {bool: pa.bool_(), int: pa.int64(), float: pa.float64(), str: pa.string()}
    schema = pa.schema([(name, types[typ]) for name, typ in ROW_FIELDS])
    cols = {name: [r.get(name) for r in rows] for name, _ in ROW_FIELDS}
    table = pa.table(cols, schema=schema)
    pq.write_table(table, out / "results.parquet")
    with open(out / "results.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow([name for name, _ in ROW_FIELDS])
        for r in rows:
            w.writerow([_csv_value(r.get(name)) for name, _ in ROW_FIELDS])


def read_table(path) -> list[dict]:
    """The rows of a ``results.parquet``."""
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


def deterministic(row: dict) -> dict:
    """A row without its machine-dependent columns (for bit-for-bit comparisons)."""
    return {k: v for k, v in row.items() if k not in DETERMINISTIC_EXCLUDE}


def summarise(rows: list[dict], meta: dict) -> dict:
    """``summary.json``: counts overall and per config/plant, failure reasons, timings."""
    def block(rs):
        n = len(rs)
        done = sum(bool(r["completed"]) for r in rs)
        return {"cases": n, "completed": done,
                "completed_fraction": done / n if n else math.nan,
                "fail_reasons": dict(sorted(Counter(r["fail_reason"] for r in rs
                                                    if not r["completed"]).items()))}

    per = {}
    for r in rows:
        per.setdefault(f"{r['plant']}/{r['config']}", []).append(r)
    walls = [r["wall_time_s"] for r in rows if math.isfinite(r["wall_time_s"])]
    return {**meta, **block(rows),
            "failed_cases": sum(not r["completed"] for r in rows),
            "errors": sum(r["fail_reason"] == "error" for r in rows),
            "case_wall_time_s_sum": sum(walls),
            "case_wall_time_s_mean": sum(walls) / len(walls) if walls else math.nan,
            "per_config": {k: block(v) for k, v in per.items()}}
