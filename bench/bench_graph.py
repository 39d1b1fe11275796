#!/usr/bin/env python3
"""Node-graph benchmark: balance command period jitter, sensor-to-actuator latency at the
plant, MPC missed cycles and the metrics of full graph runs (sim plant).

    source scripts/env.sh && flock /tmp/bike-graph.lock python bench/bench_graph.py --json

Same code as ``bike bench graph`` (``bike_bringup.bench.bench_graph``); needs the built
workspace. Runs the graph ``--runs`` times (default 3; short track, 14 km/h) and prints
``{"runs": [...], "median": {...}, "goals_met": {...}, ...}``. Goals: balance command period
jitter p99 < 2 ms, actuation latency at the plant p99 < 5 ms, no MPC cycle missed.
"""

from __future__ import annotations

import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
for pkg in ("bike_common", "bike_model", "bike_sim", "bike_bag"):
    sys.path.insert(0, os.path.join(HERE, "..", "src", pkg))
sys.path.insert(0, os.path.join(HERE, "..", "bringup", "bike_bringup"))

from bike_bringup.cli import bench_main  # noqa: E402

if __name__ == "__main__":
    sys.exit(bench_main())
