#!/usr/bin/env python3
"""What a 10 ms pause costs the code that runs after it, on this machine.

    source scripts/env.sh && python bench/bench_cold_start.py --json

The control chain sleeps between samples: every node wakes once per 10 ms, does its work and
sleeps again. On a machine where a sleeping CPU loses its caches (and TLB) to whatever else
runs on it, that work costs more than a benchmark run back to back shows. This measures it on
two pieces of the chain, in one process with nothing else of the project running:

* ``ekf_*``: ``BikeEstimator.on_imu`` (the estimator's per-sample update) on a recorded ride,
  called back to back (``hot``), after ``time.sleep(0.01)`` (``after_sleep``, as in the node),
  after a 1 ms sleep (``after_sleep_1ms``) and after a 10 ms busy wait (``after_spin``: the
  thread never gave its CPU up);
* ``publish_*``: one rclpy ``publish`` of a ``sensor_msgs/Imu`` with no subscriber (so no
  transport: serialisation and the middleware's code path only), back to back and after a
  10 ms sleep.

Reported: p50/p99 [us] of each and the ratios ``after_sleep / hot`` (medians); SCHED_FIFO 25
where permitted, as the estimator runs. A ratio near 1 means the chain's nodes run as fast in
the loop as in isolation; a large one means the machine, not the code, sets the chain's
latency (docs/graph.md, "Current figures").
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
for _pkg in ("bike_model", "bike_balance", "bike_estimation"):
    sys.path.insert(0, os.path.join(HERE, "..", "src", _pkg))

SKIP = 50


def _pause(kind: str) -> None:
    if kind == "after_sleep":
        time.sleep(0.01)
    elif kind == "after_sleep_1ms":
        time.sleep(0.001)
    elif kind == "after_spin":
        end = time.perf_counter() + 0.01
        while time.perf_counter() < end:
            pass


def ekf_times(kind: str, events, x0) -> list[float]:
    """on_imu wall times [s] over the ride's IMU samples, each after the pause ``kind``."""
    import numpy as np

    from bike_estimation.config import EstimatorConfig
    from bike_estimation.ekf import BikeEstimator
    from bike_estimation.scenario import deliver

    est = BikeEstimator(None, EstimatorConfig(), x0=x0, P0=np.eye(10) * 1e-3, t0=0.0)
    out = []
    pc = time.perf_counter
    for t, what, data in events:
        if what == "imu":
            _pause(kind)
            t0 = pc()
            est.on_imu(t, data[0], data[1])
            out.append(pc() - t0)
        else:
            deliver(est, t, what, data)
    return out[SKIP:]


def publish_times(kind: str, n: int) -> list[float]:
    """rclpy publish wall times [s] of one Imu (no subscriber), each after the pause."""
    import rclpy
    from sensor_msgs.msg import Imu

    from bike_common.node import SENSOR_QOS

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("bench_cold_start", context=ctx)
        pub = node.create_publisher(Imu, "/bench_cold_start/imu", SENSOR_QOS)
        msg = Imu()
        out = []
        for _ in range(n + SKIP):
            _pause(kind)
            t0 = time.perf_counter()
            pub.publish(msg)
            out.append(time.perf_counter() - t0)
        node.destroy_node()
        return out[SKIP:]
    finally:
        rclpy.try_shutdown(context=ctx)


def run(duration: float = 12.0, publishes: int = 500) -> dict:
    import numpy as np

    from bike_common.realtime import apply_realtime
    from bike_estimation.scenario import simulate

    res: dict = {"scheduling": apply_realtime("25")}
    ride = simulate("short", 14.0, seed=0, duration=duration, sensors="suite")
    samples: dict = {}
    # alternate the variants twice so slow drifts of the machine hit each alike
    for _rep in range(2):
        for kind in ("hot", "after_sleep", "after_sleep_1ms", "after_spin"):
            samples.setdefault(f"ekf_{kind}", []).extend(
                ekf_times(kind, ride.events, ride.truth[0]))
        for kind in ("hot", "after_sleep"):
            samples.setdefault(f"publish_{kind}", []).extend(publish_times(kind, publishes))
    for name, v in samples.items():
        a = np.asarray(v) * 1e6
        res[f"{name}_p50_us"] = round(float(np.median(a)), 1)
        res[f"{name}_p99_us"] = round(float(np.percentile(a, 99)), 1)
    for what in ("ekf", "publish"):
        res[f"{what}_sleep_over_hot"] = round(res[f"{what}_after_sleep_p50_us"]
                                              / res[f"{what}_hot_p50_us"], 2)
    for kind in ("after_sleep_1ms", "after_spin"):
        res[f"ekf_{kind[6:]}_over_hot"] = round(res[f"ekf_{kind}_p50_us"]
                                                / res["ekf_hot_p50_us"], 2)
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--duration", type=float, default=12.0, help="ride length [s] (1200 "
                    "IMU samples at 100 Hz per variant and repetition)")
    args = ap.parse_args(argv)
    res = run(args.duration)
    if args.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k:28s} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
