#!/usr/bin/env python3
"""In-process closed-loop benchmark (bike_sim.batch / bike_sim.experiment).

    python bench/bench_sim.py --json            # single runs + the full paper sweep
    python bench/bench_sim.py --json --no-sweep

Reports, for one ``bike sim`` of the ``short`` track at 14 km/h (paper setup, seed 0): the
wall time and the real-time factor (simulated / wall time), with the estimator off and on
(median of ``--repeats``); the MPC step median; and the wall time of the full Sec. V sweep
(``bike experiment paper``: both tracks, 6 speeds, 10 seeds on short, 1 on gokart) with
``--jobs`` workers (default cpu count). Single runs are single-threaded.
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

from bike_sim.batch import simulate  # noqa: E402


def bench_single(estimator: bool, repeats: int, track="short", kmh=14.0, setup="paper"):
    walls, res = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = simulate(track, kmh, 0, setup, estimator=estimator)
        walls.append(time.perf_counter() - t0)
    wall = statistics.median(walls)
    sim_t = res.metrics.sim_time_s
    return {"wall_s": round(wall, 4), "sim_s": round(sim_t, 2),
            "realtime_x": round(sim_t / wall, 1), "completed": bool(res.metrics.completed),
            "mpc_solve_p50_ms": round(res.mpc_solve_ms_p50, 4)}


def bench_sweep(jobs: int, config="paper"):
    from bike_sim import cli as sim_cli

    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="cmd")
    sim_cli.register(sub)
    with tempfile.TemporaryDirectory() as out:
        args = parser.parse_args(["experiment", "paper", "--config", config, "--out", out,
                                  "--jobs", str(jobs), "--no-progress"])
        t0 = time.perf_counter()
        saved = sys.stdout
        sys.stdout = open(os.devnull, "w")
        try:
            rc = args.func(args)
        finally:
            sys.stdout.close()
            sys.stdout = saved
        wall = time.perf_counter() - t0
        summ = json.load(open(os.path.join(out, "summary.json")))
    return {"wall_s": round(wall, 1), "runs": summ["meta"]["runs"], "jobs": jobs, "rc": rc}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--no-sweep", action="store_true")
    a = ap.parse_args(argv)
    simulate("short", 14.0, 0, "paper")  # warm up imports and caches
    out = {"short_14kmh_estimator_off": bench_single(False, a.repeats),
           "short_14kmh_estimator_on": bench_single(True, max(1, a.repeats // 2)),
           "short_14kmh_improved_off": bench_single(False, a.repeats, setup="improved")}
    if not a.no_sweep:
        out["paper_sweep"] = bench_sweep(a.jobs)
    out["load_avg_1min"] = round(os.getloadavg()[0], 2)
    if a.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
