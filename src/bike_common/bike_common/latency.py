"""Stage latencies along the sensor -> motor chain (no rclpy import).

Each node of the chain records how old the sensor sample it works on is when its callback
starts and when it publishes (the wall clock minus the sample's header stamp, in wall-time
runs), and prints the percentiles in its exit summary. Together they are the latency budget:
plant publish lag -> estimator entry -> state published -> balance entry -> command published
-> command at the plant (docs/graph.md, "Latency budget").
"""

from __future__ import annotations

from collections import deque

import numpy as np

__all__ = ["AgeStats"]


class AgeStats:
    """The last ``maxlen`` ages (ms) of one stage; the first ``skip`` are not kept (start-up)."""

    def __init__(self, maxlen: int = 20000, skip: int = 10):
        self._values: deque[float] = deque(maxlen=maxlen)
        self._skip = skip

    def add(self, ms: float) -> None:
        if self._skip > 0:
            self._skip -= 1
            return
        self._values.append(ms)

    def __len__(self) -> int:
        return len(self._values)

    def summary(self) -> dict:
        """``{"n", "p50_ms", "p99_ms", "max_ms"}`` (just ``{"n": 0}`` when empty)."""
        if not self._values:
            return {"n": 0}
        a = np.fromiter(self._values, float)
        return {"n": int(a.size), "p50_ms": round(float(np.percentile(a, 50)), 4),
                "p99_ms": round(float(np.percentile(a, 99)), 4),
                "max_ms": round(float(a.max()), 4)}
