"""Estimator cost benchmark: wall time per IMU message (predict + update) and cycle share.

A recorded run (plant + SensorSuite on the ``short`` track at 14 km/h, 100 Hz IMU/encoders,
10 Hz GNSS) is replayed into a :class:`~bike_estimation.ekf.BikeEstimator`; every ``on_*`` call
is timed with ``time.perf_counter``.  Reported:

* ``update_p50_ms`` / ``update_p99_ms``: one ``on_imu`` call (prediction to the stamp, the
  6-D IMU update with gating, the history snapshot), wall time, for each message the minimum
  over ``repeats`` replays (so time the process spent preempted by other load on a shared
  machine does not count; ``update_raw_p99_ms`` is the plain p99 over all replays and
  ``update_cpu_p99_ms`` the p99 of the thread CPU time);
* ``cycle_p50_ms`` / ``cycle_p99_ms`` and ``cycle_share_p50`` / ``cycle_share_p99``: all
  estimator calls of one 10 ms control cycle (IMU, steer, wheel, command, GNSS when due,
  plus one ``estimate()``) and their share of the 10 ms period;
* ``gnss_p50_ms`` (pymap3d conversion + 2-D update) and ``late_gnss_p50_ms`` (a GNSS fix
  delivered 100 ms late, i.e. a re-run of ~10 cycles).

Single thread; the goal is ``update_p99_ms < 1``.
"""

from __future__ import annotations

import json
import time

import numpy as np

__all__ = ["run_bench", "main"]


def _pct(a, q):
    return float(np.percentile(np.asarray(a) * 1e3, q))


def run_bench(duration=30.0, repeats=3, seed=0, late_every=10) -> dict:
    """Run the benchmark and return the result dict (see module docstring)."""
    from .config import EstimatorConfig
    from .ekf import BikeEstimator
    from .scenario import simulate

    run = simulate("short", 14.0, seed=seed, duration=duration, sensors="suite")
    # group events by control cycle
    cycles = []
    cur_t, cur = None, []
    for ev in run.events:
        if ev[0] != cur_t:
            if cur:
                cycles.append(cur)
            cur_t, cur = ev[0], []
        cur.append(ev)
    if cur:
        cycles.append(cur)
    imu_all, cyc_all, gnss_t, late_t, cpu_t = [], [], [], [], []
    pc = time.perf_counter
    tc = time.thread_time
    for _rep in range(repeats):
        imu_t, cyc_t = [], []
        est = BikeEstimator(None, EstimatorConfig(), x0=run.truth[0],
                            P0=np.diag([0.05, 0.05, 0.02, 0.05, 0.01, 0.02, 0.005, 0.1,
                                        0.005, 0.005]) ** 2, t0=0.0)
        held = None
        for ci, cyc in enumerate(cycles):
            c0 = pc()
            for t, kind, data in cyc:
                if kind == "imu":
                    c1 = tc()
                    t0 = pc()
                    est.on_imu(t, data[0], data[1])
                    imu_t.append(pc() - t0)
                    cpu_t.append(tc() - c1)
                elif kind == "steer":
                    est.on_steer(t, data)
                elif kind == "wheel":
                    est.on_wheel(t, data)
                elif kind == "command":
                    est.on_command(t, *data)
                else:
                    if late_every and (ci // 10) % late_every == late_every - 1:
                        held = (t, data)      # deliver this fix 100 ms late
                        continue
                    t0 = pc()
                    est.on_gnss(t, *data)
                    gnss_t.append(pc() - t0)
            if held is not None and cyc[0][0] >= held[0] + 0.1 - 1e-9:
                t0 = pc()
                est.on_gnss(held[0], *held[1])
                late_t.append(pc() - t0)
                held = None
            est.estimate()
            cyc_t.append(pc() - c0)
        imu_all.append(imu_t)
        cyc_all.append(cyc_t)
    imu_t = np.min(imu_all, axis=0)
    cyc_t = np.min(cyc_all, axis=0)
    period = 0.01
    return {
        "update_p50_ms": round(_pct(imu_t, 50), 4),
        "update_p99_ms": round(_pct(imu_t, 99), 4),
        "update_max_ms": round(_pct(imu_t, 100), 4),
        "update_raw_p99_ms": round(_pct(np.ravel(imu_all), 99), 4),
        "update_cpu_p99_ms": round(_pct(cpu_t, 99), 4),
        "cycle_p50_ms": round(_pct(cyc_t, 50), 4),
        "cycle_p99_ms": round(_pct(cyc_t, 99), 4),
        "cycle_share_p50": round(_pct(cyc_t, 50) / (period * 1e3), 4),
        "cycle_share_p99": round(_pct(cyc_t, 99) / (period * 1e3), 4),
        "gnss_p50_ms": round(_pct(gnss_t, 50), 4) if gnss_t else None,
        "late_gnss_p50_ms": round(_pct(late_t, 50), 4) if late_t else None,
        "imu_messages": len(imu_t),
        "cycles": len(cyc_t),
        "repeats": repeats,
        "goal_update_p99_ms": 1.0,
        "meets_goal": _pct(imu_t, 99) < 1.0,
    }


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(ap)
    return handle(ap.parse_args(argv))


def add_arguments(ap):
    ap.add_argument("--duration", type=float, default=30.0, help="simulated seconds (30)")
    ap.add_argument("--repeats", type=int, default=3, help="replays of the recorded run (3)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true", help="print one JSON object")


def handle(args) -> int:
    out = run_bench(duration=args.duration, repeats=args.repeats, seed=args.seed)
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:22s} {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
