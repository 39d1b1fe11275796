#!/usr/bin/env python3
"""Estimator benchmark: EKF cost per IMU message and share of the 10 ms control cycle.

    python bench/bench_estimator.py --json

Prints ``{"update_p50_ms": .., "update_p99_ms": .., ...}`` (see ``bike_estimation.bench``).
"""

from __future__ import annotations

import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
for pkg in ("bike_model", "bike_balance", "bike_estimation"):
    sys.path.insert(0, os.path.join(HERE, "..", "src", pkg))

from bike_estimation.bench import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
