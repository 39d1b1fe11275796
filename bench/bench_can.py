#!/usr/bin/env python3
"""CAN bridge benchmark: ``bench/bench_can.py [--json] [--frames N] [--trials M]`` (same code as
``bike bench can``): receive-path frames/s (direct, fuzz, through the virtual bus + Notifier)
and the steer watchdog latency from virtual-bus frame timestamps.

Runs from the repository root without a colcon build: the package source directories are put
on ``sys.path`` when the packages are not importable.
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for pkg, where in (("bike_can_bridge", "hardware"), ("bike_model", "src"), ("bike_sim", "src")):
    try:
        __import__(pkg)
    except ImportError:
        sys.path.insert(0, str(ROOT / where / pkg))

from bike_can_bridge.bench import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
