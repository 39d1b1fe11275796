#!/usr/bin/env python3
"""Balance-node benchmark: state -> command latency vs a minimal relay, and period jitter.

    source scripts/env.sh && python bench/bench_balance_node.py --json [--duration 60]

Same code as ``bike bench balance`` (``bike_balance.bench``); needs the built workspace (it
starts the installed balance_node, balance_relay and balance_bench_driver). Prints
``{"latency_p50_ms": .., "latency_p99_ms": .., "relay_p50_ms": .., "relay_p99_ms": ..,
"jitter_p99_ms": .., ...}``.
"""

from __future__ import annotations

import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
for pkg in ("bike_common", "bike_model", "bike_balance"):
    sys.path.insert(0, os.path.join(HERE, "..", "src", pkg))

from bike_balance.bench import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
