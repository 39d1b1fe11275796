"""Stops that crash: exit codes of nodes stopped by SIGINT, rclpy's signal handling against the
stack's own (``bike_common.node.StopSignals``), side by side.

Each round starts ``--at-once`` copies of a node (estimator_node, plant_node, recorder) in one
ROS domain, waits until each spins, sends SIGINT to all of them at once (as the graph's
shutdown does) and reaps them. Rounds alternate between ``BIKE_SIGNALS=rclpy`` (rclpy's
handler: a thread of rclpy shuts the context down while the main thread destroys the node)
and the default. ``--burners N`` keeps N busy-loop processes running meanwhile (a loaded
host). The signal follows each node's "up" line after 0 to 0.3 s (a different delay each
round, :data:`DELAYS`). Reported per node and handling: how many stops exited 0 and how
many died of a signal (-11: SIGSEGV).

    python bench/bench_stop_signals.py [--rounds 10] [--at-once 4] [--burners 2]
                                       [--nodes estimator_node] [--json]
"""

from __future__ import annotations

import argparse
import collections
import json
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

NODES = {
    "estimator_node": ("bike_estimation", "estimator_node", "estimator up"),
    "plant_node": ("bike_sim", "plant_node", "plant on track"),
    "recorder": ("bike_bag", "recorder", "recording to"),
}
HANDLINGS = ("rclpy", "bike")
#: the signal's delay after the "up" line [s]: right after it the node is still between its
#: construction and its first spin (the garbage collector's freeze, the executor)
DELAYS = (0.0, 0.01, 0.03, 0.1, 0.3)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=10, help="rounds per node and handling")
    ap.add_argument("--at-once", type=int, default=4, help="copies of the node per round")
    ap.add_argument("--burners", type=int, default=2,
                    help="busy-loop processes beside the nodes (0: a quiet host)")
    ap.add_argument("--nodes", nargs="+", default=list(NODES), choices=list(NODES))
    ap.add_argument("--json", action="store_true", help="print only the JSON result")
    a = ap.parse_args(argv)

    from bike_common.procs import ProcessGroup
    from bike_common.rosenv import dds_env, executable, pick_domain_id, release_domain_id

    codes = {n: {h: collections.Counter() for h in HANDLINGS} for n in a.nodes}
    domain = pick_domain_id()
    burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
               for _ in range(a.burners)]
    try:
        base = dds_env(domain)
        with tempfile.TemporaryDirectory(prefix="bench_stop_") as tmp:
            tmp = Path(tmp)
            for node in a.nodes:
                pkg, exe, up = NODES[node]
                for i in range(2 * a.rounds):
                    handling = HANDLINGS[i % 2]
                    env = dict(base)
                    if handling == "rclpy":
                        env["BIKE_SIGNALS"] = "rclpy"
                    with ProcessGroup(log_dir=tmp / "logs", env=env) as g:
                        group = []
                        for k in range(a.at_once):
                            args = [executable(pkg, exe), "--ros-args", "-r",
                                    f"__node:={node}_{k}"]
                            if node == "recorder":
                                args += ["-p", f"output:={tmp / f'{i}_{k}.mcap'}"]
                            group.append(g.start(f"{node}_{handling}_{i}_{k}", args))
                        for p in group:
                            p.wait_for_log(up, timeout=60.0, poll=0.005)
                        time.sleep(DELAYS[i // 2 % len(DELAYS)])   # where in the start it lands
                        for p in group:
                            if p.alive():
                                p.popen.send_signal(signal.SIGINT)
                        for p in group:   # one signal each (a second interrupts a stop)
                            codes[node][handling][p.wait_exit(20.0)] += 1
                    if not a.json:
                        print(f"{node} round {i + 1}/{2 * a.rounds} ({handling}): "
                              f"{dict(codes[node][handling])}", file=sys.stderr, flush=True)
    finally:
        for b in burners:   # by pid, the ones started here
            b.kill()
            b.wait()
        release_domain_id(domain)
    result = {n: {h: {"stops": sum(c.values()), "exit_0": c.get(0, 0),
                      "sigsegv": c.get(-11, 0), "codes": {str(k): v for k, v in c.items()}}
                  for h, c in by.items()} for n, by in codes.items()}
    print(json.dumps({"rounds": a.rounds, "at_once": a.at_once, "burners": a.burners,
                      "nodes": result}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
