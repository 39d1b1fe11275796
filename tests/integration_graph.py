#!/usr/bin/env python3
"""One ride of the whole node graph with its checks (:mod:`bike_bringup.ride_check`).

    source scripts/env.sh && python tests/integration_graph.py [--plant can] [--seed 1]
"""

import sys

from bike_bringup.ride_check import main

if __name__ == "__main__":
    sys.exit(main())
