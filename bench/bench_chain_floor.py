"""The floor of a three-hop rclpy chain on this machine: what the control chain costs with no
work in it.

    source scripts/env.sh && python bench/bench_chain_floor.py --json [--duration 20]

A source process publishes a stamped sensor_msgs/Imu at 100 Hz from an executor timer (as the
plant does); relay 1 and relay 2 republish it on arrival (as estimator and balance do); the
source takes it back (as the plant takes the steer command). Same QoS as the chain (best
effort, depth 5), SCHED_FIFO 30 for the source and 25 for the relays where permitted (as
``bike run``), the project's loopback DDS profile, one process each. Per executor (``lean`` and
``standard``, alternated ``--pairs`` times): the loop age at the source (now - stamp; the stamp
is taken at publish) p50/p99, and relay 2's publish period jitter |period - 10 ms| p99 (what the
graph benchmark calls balance command period jitter). Medians over the pairs.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

ROLES = {"source": ("/floor/c", "/floor/a"), "relay1": ("/floor/a", "/floor/b"),
         "relay2": ("/floor/b", "/floor/c")}
PRIORITY = {"source": 30, "relay1": 25, "relay2": 25}
SKIP = 100   # the first second: discovery, warm-up


def _node_main(role: str, duration: float, out_path: str) -> int:
    """One process of the chain (runs in the child)."""
    import gc

    import numpy as np
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu

    from bike_common.executor import make_executor
    from bike_common.realtime import apply_realtime

    apply_realtime()
    rclpy.init()
    node = rclpy.create_node(f"floor_{role}")
    qos = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT,
                     history=HistoryPolicy.KEEP_LAST)
    intopic, outtopic = ROLES[role]
    pub = node.create_publisher(Imu, outtopic, qos)
    clock = node.get_clock()
    ages, pubs = [], []

    def now_ns():
        return clock.now().nanoseconds

    if role == "source":
        def tick():
            m = Imu()
            m.header.stamp = clock.now().to_msg()
            pub.publish(m)

        def back(m):
            st = m.header.stamp
            ages.append((now_ns() - (st.sec * 1_000_000_000 + st.nanosec)) * 1e-6)

        node.create_timer(0.01, tick)
        node.create_subscription(Imu, intopic, back, qos)
    else:
        def relay(m):
            pub.publish(m)
            pubs.append(now_ns())

        node.create_subscription(Imu, intopic, relay, qos)
    gc.collect()
    gc.freeze()
    ex = make_executor()
    ex.add_node(node)
    end = time.monotonic() + duration
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.1)
    out = {}
    if role == "source" and len(ages) > SKIP:
        a = np.array(ages[SKIP:])
        out = {"n": len(a), "age_p50_ms": float(np.percentile(a, 50)),
               "age_p99_ms": float(np.percentile(a, 99))}
    elif role == "relay2" and len(pubs) > SKIP + 1:
        j = np.abs(np.diff(np.array(pubs[SKIP:])) * 1e-6 - 10.0)
        out = {"n": len(j), "jitter_p99_ms": float(np.percentile(j, 99))}
    Path(out_path).write_text(json.dumps(out))
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def run_once(executor: str, duration: float, workdir: Path) -> dict:
    """One chain with ``executor``; returns the source's and relay 2's figures."""
    from bike_common.executor import EXECUTOR_ENV
    from bike_common.procs import ProcessGroup
    from bike_common.realtime import env_with_priority, realtime_permitted
    from bike_common.rosenv import dds_env, pick_domain_id, release_domain_id

    domain = pick_domain_id()
    rt = realtime_permitted(max(PRIORITY.values()))[0]
    results = {}
    try:
        base = dds_env(domain)
        base[EXECUTOR_ENV] = executor
        with ProcessGroup(log_dir=workdir / "logs" / executor) as group:
            procs = {}
            for role in ("relay1", "relay2", "source"):   # the source last: relays listen
                env = env_with_priority(base, PRIORITY[role] if rt else None)
                out = workdir / f"{executor}-{role}.json"
                results[role] = out
                extra = 1.5 if role != "source" else 0.0
                procs[role] = group.start(role, [sys.executable, __file__, "--node", role,
                                                 "--duration", str(duration + extra),
                                                 "--out", str(out)], env=env)
                if role != "source":
                    time.sleep(0.5)
            for p in procs.values():
                p.popen.wait(timeout=duration + 60)
        src = json.loads(results["source"].read_text() or "{}")
        rel = json.loads(results["relay2"].read_text() or "{}")
    finally:
        release_domain_id(domain)
    return {**src, **{k: v for k, v in rel.items() if k != "n"}, "realtime": rt}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="seconds per chain")
    ap.add_argument("--pairs", type=int, default=2, help="lean/standard pairs")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--node", choices=sorted(ROLES), help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.node:
        return _node_main(args.node, args.duration, args.out)
    import tempfile

    runs = {"lean": [], "standard": []}
    with tempfile.TemporaryDirectory(prefix="chain-floor-") as tmp:
        for _ in range(args.pairs):
            for ex in ("lean", "standard"):
                runs[ex].append(run_once(ex, args.duration, Path(tmp)))
    rep = {}
    for ex, rows in runs.items():
        med = {k: statistics.median(r[k] for r in rows if k in r)
               for k in ("age_p50_ms", "age_p99_ms", "jitter_p99_ms")
               if any(k in r for r in rows)}
        rep[ex] = {"runs": rows, "median": med}
    if args.json:
        print(json.dumps(rep))
    else:
        for ex, r in rep.items():
            m = r["median"]
            print(f"{ex:8s} loop age p50 {m.get('age_p50_ms', float('nan')):.2f} ms, p99 "
                  f"{m.get('age_p99_ms', float('nan')):.2f} ms; relay-2 period jitter p99 "
                  f"{m.get('jitter_p99_ms', float('nan')):.2f} ms ({len(r['runs'])} runs)")
    return 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
