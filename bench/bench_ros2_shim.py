"""The ``ros2`` shim's call time: a warm call through its daemon against the same call asking the
graph itself (``--no-daemon``), side by side.

A plant_node runs in a test domain (the graph to look at) and the daemon beside it. Each round
times, for every command, one call through the daemon and one with ``--no-daemon`` (wall time
of the whole ``ros2`` process, as a user at a shell sees it). Reported: the median and the
largest of each, per command.

    python bench/bench_ros2_shim.py [--rounds 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

COMMANDS = (("topic", "list"), ("node", "list"), ("service", "list"),
            ("param", "get", "plant_node", "seed"), ("node", "info", "/plant_node"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--json", action="store_true", help="print only the JSON result")
    a = ap.parse_args(argv)

    from bike_common import ros2_daemon
    from bike_common.procs import ProcessGroup
    from bike_common.rosenv import (
        dds_env,
        executable,
        pick_domain_id,
        release_domain_id,
        repo_root,
    )
    from bike_common.waiting import wait_until

    shim = str(repo_root() / "scripts" / "ros2shim" / "ros2")
    domain = pick_domain_id()
    times: dict[str, dict[str, list[float]]] = {" ".join(c): {"daemon": [], "direct": []}
                                                for c in COMMANDS}
    try:
        with tempfile.TemporaryDirectory(prefix="bd", dir="/tmp") as run_dir, \
                ProcessGroup(log_dir=None) as g:
            env = {**dds_env(domain), "XDG_RUNTIME_DIR": run_dir, "BIKE_ROS2_DAEMON": "1"}
            g.start("daemon", [sys.executable, "-m", "bike_common.ros2_daemon",
                               "--idle-exit", "600"], env=env)
            plant = g.start("plant", [str(executable("bike_sim", "plant_node")), "--ros-args",
                                      "-p", "min_hold_s:=0.5"], env=env)
            wait_until(lambda: ros2_daemon.request({"op": "ping"}, env), 30.0,
                       what="the daemon")
            time.sleep(3.0)   # discovery settles for both ways alike
            assert plant.alive()
            for _ in range(a.rounds):
                for cmd in COMMANDS:
                    for how, extra in (("daemon", []), ("direct", ["--no-daemon"])):
                        t0 = time.perf_counter()
                        out = subprocess.run([shim, *cmd, *extra], env=env,
                                             capture_output=True, text=True, timeout=60)
                        dt = time.perf_counter() - t0
                        if out.returncode != 0:
                            raise SystemExit(f"{' '.join(cmd)} ({how}): {out.stderr.strip()}")
                        times[" ".join(cmd)][how].append(dt)
            subprocess.run([shim, "daemon", "stop"], env=env, capture_output=True, timeout=30)
    finally:
        release_domain_id(domain)
    result = {c: {how: {"median_s": round(statistics.median(v), 3),
                        "max_s": round(max(v), 3)} for how, v in by.items()}
              for c, by in times.items()}
    if not a.json:
        for c, by in result.items():
            print(f"{c:28s} daemon {by['daemon']['median_s']:.3f} s (max "
                  f"{by['daemon']['max_s']:.3f}), direct {by['direct']['median_s']:.3f} s "
                  f"(max {by['direct']['max_s']:.3f})", file=sys.stderr)
    print(json.dumps({"rounds": a.rounds, "host_cpus": os.cpu_count(), "calls": result},
                     indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
