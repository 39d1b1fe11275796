#!/usr/bin/env python3
"""Campaign execution benchmark (bike_sim.campaign): speed-up and per-case overhead.

    python bench/bench_campaign.py --json              # 200 cases, 1 and 2 workers
    python bench/bench_campaign.py --json --repeats 3 --cases 100

Runs one campaign of ``--cases`` (rounded up to a multiple of 20) short cases (S-curves of
radius 6-12 m after an 8 m straight, 8-16 km/h, improved setup; about 0.1-0.3 s each) on the
local process pool and on a Dask LocalCluster (127.0.0.1), each with 1 and 2 workers,
interleaved (pool 1, pool 2, dask 1, dask 2 per repeat). Reports per backend the medians over
``--repeats`` of

* ``run_wall_s``: wall time of the execution (cluster start-up excluded, reported apart as
  ``startup_s``), and ``speedup_2_vs_1``: the 1-worker over the 2-worker run wall time
  (goal >= 1.8);
* ``overhead_pct``: per-case overhead (scheduling, result transfer, writing the case file)
  relative to the case's own run time, ``(workers * run_wall - sum(case wall)) / sum(case
  wall)``; with 2 workers it includes the idle tail at the end (goal < 5 %);

and whether every run gave the same rows (``identical``, wall time excluded).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
for pkg in ("bike_common", "bike_model", "bike_balance", "bike_mpc", "bike_estimation",
            "bike_sim"):
    sys.path.insert(0, os.path.join(HERE, "..", "src", pkg))

from bike_sim.campaign.backends import DaskBackend, LocalPool  # noqa: E402
from bike_sim.campaign.run import run_campaign  # noqa: E402
from bike_sim.campaign.spec import parse_spec  # noqa: E402
from bike_sim.campaign.store import deterministic  # noqa: E402


def bench_spec(n_cases: int):
    radii = [6, 8, 10, 12]
    speeds = [8, 10, 12, 14, 16]
    seeds = max(1, -(-n_cases // (len(radii) * len(speeds))))
    return parse_spec({"name": "bench", "configs": ["improved"],
                       "tracks": [{"s_curve": {"radius_m": radii, "straight_m": 8,
                                               "exit_m": 5}}],
                       "speeds_kmh": speeds, "seeds": seeds})


class _Backend:
    """Wraps a backend: enters it ahead of the run, so start-up is timed apart."""

    def __init__(self, inner):
        self.inner = inner
        self.restarts = 0

    def describe(self):
        return self.inner.describe()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        pass

    def run(self, cases, on_result):
        self.inner.run(cases, on_result)


def one_run(kind: str, workers: int, spec) -> dict:
    t0 = time.perf_counter()
    inner = LocalPool(workers) if kind == "pool" else DaskBackend(f"local:{workers}")
    inner.__enter__()
    startup = time.perf_counter() - t0
    try:
        with tempfile.TemporaryDirectory() as out:
            summ = run_campaign(spec, out, _Backend(inner), progress=False, write_report=False)
    finally:
        inner.__exit__(None, None, None)
    case_sum = summ["case_wall_time_s_sum"]
    run_wall = summ["run_wall_time_s"]
    return {"backend": kind, "workers": workers, "cases": summ["cases"],
            "startup_s": startup, "run_wall_s": run_wall, "case_wall_sum_s": case_sum,
            "overhead_pct": 100.0 * (workers * run_wall - case_sum) / case_sum,
            "rows": [deterministic(r) for r in summ["results"]]}


def _same_rows(a, b) -> bool:
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--cases", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--backends", default="pool,dask", help="pool, dask or both (default)")
    a = ap.parse_args(argv)
    spec = bench_spec(a.cases)
    runs = []
    for _ in range(a.repeats):
        for kind in a.backends.split(","):
            for w in (1, 2):
                runs.append(one_run(kind, w, spec))
    ref = runs[0]["rows"]
    out = {"cases": runs[0]["cases"], "repeats": a.repeats,
           "identical": all(_same_rows(ref, r["rows"]) for r in runs)}
    for kind in a.backends.split(","):
        sec = {}
        for w in (1, 2):
            rs = [r for r in runs if r["backend"] == kind and r["workers"] == w]
            sec[f"workers_{w}"] = {k: round(statistics.median(r[k] for r in rs), 3)
                                   for k in ("startup_s", "run_wall_s", "case_wall_sum_s",
                                             "overhead_pct")}
        sec["case_wall_mean_s"] = round(sec["workers_1"]["case_wall_sum_s"] / out["cases"], 4)
        sec["speedup_2_vs_1"] = round(sec["workers_1"]["run_wall_s"]
                                      / sec["workers_2"]["run_wall_s"], 3)
        out[kind] = sec
    out["load_avg_1min"] = round(os.getloadavg()[0], 2)
    if a.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
