"""A campaign end to end: expand, skip what is done, run the rest, write tables and report."""

from __future__ import annotations

import json
import time
from pathlib import Path

from . import report as _report
from .cases import expand
from .spec import CampaignSpec
from .store import CaseStore, summarise, write_tables

__all__ = ["run_campaign"]


def run_campaign(spec: CampaignSpec, out, backend, resume: bool = False,
                 progress: bool = True, write_report: bool = True) -> dict:
    """Run ``spec`` into ``out`` with ``backend`` (a :mod:`.backends` object, entered here).

    Returns the summary (``summary.json``) with ``results``: the rows in case order.
    Raises StoreError (directory of another campaign) and BackendError.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    cases = expand(spec)
    store = CaseStore(out)
    done = store.open(spec.name, spec.digest, len(cases), resume)
    todo = [c for c in cases if c["case_id"] not in done]
    skipped = len(cases) - len(todo)
    bar = None
    if progress:
        from bike_common.progress import progress_bar

        bar = progress_bar(total=len(cases), unit="case", desc=spec.name, initial=skipped,
                           smoothing=0.1)

    def on_result(row):
        if store.put(row) and bar is not None:
            bar.update(1)

    try:
        with backend as be:
            t_run = time.perf_counter()
            be.run(todo, on_result)
            run_wall = time.perf_counter() - t_run
    finally:
        if bar is not None:
            bar.close()
    rows = store.load(cases)
    write_tables(rows, out)
    meta = {"name": spec.name, "digest": spec.digest, "backend": backend.describe(),
            "ran": len(todo), "resumed_from": skipped, "missing": len(cases) - len(rows),
            "pool_restarts": backend.restarts,
            "duplicate_results_ignored": store.duplicates,
            "wall_time_s": time.perf_counter() - t0, "run_wall_time_s": run_wall}
    summary = summarise(rows, meta)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if write_report:
        _report.write_report(rows, spec, summary, out)
    summary["results"] = rows
    return summary
