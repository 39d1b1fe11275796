#!/usr/bin/env python3
"""MPC benchmark: ``bench/bench_mpc.py [--json] [--hp 10 50]`` (same code as ``bike bench mpc``).

Runs from the repository root without a colcon build: the package source directories are put
on ``sys.path`` when the packages are not importable.
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for pkg in ("bike_mpc", "bike_model", "bike_balance"):
    try:
        __import__(pkg)
    except ImportError:
        sys.path.insert(0, str(ROOT / "src" / pkg))

from bike_mpc.bench import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
