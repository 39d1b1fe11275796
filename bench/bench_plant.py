#!/usr/bin/env python3
"""Plant benchmark, point mass and Whipple bicycle side by side.

    python bench/bench_plant.py --json
    python bench/bench_plant.py --json --repeats 5

Two measurements per plant, interleaved repeat by repeat (point mass, Whipple, point mass, ...)
so that the host's load hits both alike; medians over ``--repeats``:

* ``closed_loop_rtf``: the in-process closed loop (plant at 1 kHz + balance PID at 100 Hz +
  MPC at 10 Hz, ``bike_sim.batch.simulate``, ``improved`` setup, ``short`` track at 14 km/h,
  seed 0): simulated time over wall time on one core (goal for the Whipple plant: >= 50).
* ``tick_ms_p50`` / ``tick_ms_p99``: what ``plant_node`` computes per 100 Hz tick:
  ``SimPlant.advance_to(t + 0.01, exact=True)`` (ten 1 ms plant steps, the sensor samples)
  with a balancing steer-rate command, over 20 s of riding (goal: p99 < 2 ms).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
for pkg in ("bike_common", "bike_model", "bike_balance", "bike_mpc", "bike_estimation",
            "bike_sim"):
    sys.path.insert(0, os.path.join(HERE, "..", "src", pkg))

from bike_model.sim_plant import SimPlant, SimPlantConfig  # noqa: E402
from bike_sim.batch import simulate  # noqa: E402

PLANTS = ("pointmass", "whipple")


def closed_loop_rtf(plant: str) -> float:
    res = simulate("short", 14.0, 0, "improved", plant=plant)
    if not res.metrics.completed:
        raise RuntimeError(f"{plant}: the benchmark ride did not complete")
    return float(res.metrics.sim_time_s) / float(res.metrics.wall_time_s)


def tick_times_ms(plant: str, seconds: float = 20.0) -> np.ndarray:
    sim = SimPlant(None, SimPlantConfig(seed=0, min_hold_s=0.0, plant_model=plant),
                   v0=14 / 3.6)
    sim.command(0.0, 14 / 3.6)
    out = []
    t = 0.0
    for _ in range(int(seconds / 0.01)):
        s = sim.plant.state
        sim.command(20.0 * float(s[4]) + 2.0 * float(s[5]), 14 / 3.6)  # keeps it up
        t += 0.01
        t0 = time.perf_counter()
        sim.advance_to(t, exact=True)
        out.append((time.perf_counter() - t0) * 1e3)
        if sim.fallen:
            raise RuntimeError(f"{plant}: fell during the tick benchmark")
    return np.array(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    rtf = {p: [] for p in PLANTS}
    p50 = {p: [] for p in PLANTS}
    p99 = {p: [] for p in PLANTS}
    for p in PLANTS:  # warm-up: imports, the Whipple library, OSQP set-up
        closed_loop_rtf(p)
    for _ in range(args.repeats):
        for p in PLANTS:
            rtf[p].append(closed_loop_rtf(p))
            ticks = tick_times_ms(p)
            p50[p].append(float(np.percentile(ticks, 50)))
            p99[p].append(float(np.percentile(ticks, 99)))
    out = {p: {"closed_loop_rtf": round(statistics.median(rtf[p]), 1),
               "tick_ms_p50": round(statistics.median(p50[p]), 3),
               "tick_ms_p99": round(statistics.median(p99[p]), 3)} for p in PLANTS}
    out["whipple_over_pointmass_time"] = round(
        out["pointmass"]["closed_loop_rtf"] / out["whipple"]["closed_loop_rtf"], 2)
    out["goals"] = {"whipple_closed_loop_rtf_ge_50": out["whipple"]["closed_loop_rtf"] >= 50,
                    "whipple_tick_p99_lt_2ms": out["whipple"]["tick_ms_p99"] < 2.0}
    out["repeats"] = args.repeats
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:28s} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
