#!/usr/bin/env python3
"""Plant throughput benchmark: RK4 steps per second and real-time factor at 1 kHz.

    python bench/bench_plant.py --json

Measures ``Plant.advance`` (the inner loop the batch runner uses: 10 plant steps per 100 Hz
control step, with the Sec. V-A disturbance callable) and ``Plant.step`` (one call per step,
returns an ndarray). Median of several repeats; single thread.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src", "bike_model"))

from bike_model.noise import PaperNoise  # noqa: E402
from bike_model.plant import Plant, upright_state  # noqa: E402


def bench_advance(n_steps, with_disturbance=True):
    noise = PaperNoise(0)
    plant = Plant(dt=1e-3, disturbance=noise.disturbance if with_disturbance else None)
    plant.reset(upright_state(14 / 3.6))
    # a balancing-like input: small P feedback on lean every 10 steps (keeps the bike up)
    t0 = time.perf_counter()
    for _ in range(n_steps // 10):
        s = plant.state
        u = 20.0 * s[4] + 2.0 * s[5]
        plant.advance(u, 14 / 3.6, 0.01)
    dt = time.perf_counter() - t0
    return (n_steps // 10) * 10 / dt, plant.fallen


def bench_step(n_steps):
    plant = Plant(dt=1e-3)
    plant.reset(upright_state(14 / 3.6))
    t0 = time.perf_counter()
    for _ in range(n_steps):
        plant.step(0.0, 14 / 3.6)
    return n_steps / (time.perf_counter() - t0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000, help="steps per repeat")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    adv, adv_nd, stp = [], [], []
    fell = False
    for _ in range(args.repeats):
        r, f = bench_advance(args.steps)
        adv.append(r)
        fell |= f
        adv_nd.append(bench_advance(args.steps, with_disturbance=False)[0])
        stp.append(bench_step(args.steps // 2))
    med = statistics.median(adv)
    out = {
        "steps_per_s": round(med),
        "steps_per_s_no_disturbance": round(statistics.median(adv_nd)),
        "steps_per_s_step_api": round(statistics.median(stp)),
        "realtime_factor_1khz": round(med / 1000.0, 1),
        "target_steps_per_s": 100_000,
        "meets_target": med >= 100_000,
        "repeats": args.repeats,
        "steps_per_repeat": args.steps,
        "python": sys.version.split()[0],
        "bike_fell_during_bench": fell,
    }
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:32s} {v}")
    return 0 if out["meets_target"] else 1


if __name__ == "__main__":
    sys.exit(main())
