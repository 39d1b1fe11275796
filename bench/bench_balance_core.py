"""Benchmark of the bike_balance core: PID update cost, closed-loop run, PSO tuning.

Run: ``.venv/bin/python bench/bench_balance_core.py [--quick]`` (prints JSON lines).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "src" / "bike_balance"), str(ROOT / "src" / "bike_model")]

import numpy as np  # noqa: E402

from bike_balance import BalancePid  # noqa: E402
from bike_balance.closed_loop import run_balance  # noqa: E402
from bike_balance.tuning import tune_pid  # noqa: E402
from bike_model.units import kmh_to_ms  # noqa: E402


def bench_update(n: int = 20000) -> dict:
    pid = BalancePid()
    rng = np.random.default_rng(0)
    phi = rng.normal(0, 0.01, n).tolist()
    dt_ns = np.empty(n)
    for k in range(n):
        t0 = time.perf_counter_ns()
        pid.update(0.0, phi[k], 0.0, 0.01)
        dt_ns[k] = time.perf_counter_ns() - t0
    return {"bench": "pid_update", "n": n, "median_us": float(np.median(dt_ns)) / 1e3,
            "p99_us": float(np.percentile(dt_ns, 99)) / 1e3}


def bench_closed_loop(duration: float) -> dict:
    t0 = time.perf_counter()
    run = run_balance(BalancePid(), kmh_to_ms(14.0), duration=duration, phi0=math.radians(5),
                      seed=0)
    wall = time.perf_counter() - t0
    return {"bench": "closed_loop_14kmh", "sim_s": duration, "wall_s": wall,
            "plant_steps_per_s": duration * 1000 / wall, "fallen": run.fallen}


def bench_tune(seed: int, iterations: int) -> dict:
    res = tune_pid(seed=seed, iterations=iterations)
    return {"bench": "tune_pid", "seed": seed, "iterations": res.iterations,
            "stop": res.stop_reason, "wall_s": res.wall_time_s, **res.summary()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short runs")
    args = ap.parse_args()
    print(json.dumps(bench_update(2000 if args.quick else 20000)))
    print(json.dumps(bench_closed_loop(5.0 if args.quick else 60.0)))
    print(json.dumps(bench_tune(0, 20 if args.quick else 1000)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
