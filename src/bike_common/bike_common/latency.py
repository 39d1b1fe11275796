"""Stage latencies along the sensor -> motor chain (no rclpy import).

Each node of the chain records how old the sensor sample it works on is when its callback
starts and when it publishes (the wall clock minus the sample's header stamp, in wall-time
runs), and prints the percentiles in its exit summary. Together they are the latency budget:
plant publish lag -> estimator entry -> state published -> balance entry -> command published
-> command at the plant (docs/graph.md, "Latency trace and budget").

With ``$BIKE_LATENCY_TRACE`` set to a directory, each node also writes every sample of its
stages, keyed by the sensor stamp, to ``<dir>/<node>.json`` at exit (:func:`write_trace`), so
one slow cycle can be followed through the chain (:func:`merge_traces`).
"""

from __future__ import annotations

import json
import os
import sys
from collections import deque
from pathlib import Path

import numpy as np

__all__ = ["TRACE_ENV", "AgeStats", "merge_traces", "write_trace"]

#: Environment variable: directory for the per-sample stage traces (unset: none written).
TRACE_ENV = "BIKE_LATENCY_TRACE"


class AgeStats:
    """The last ``maxlen`` ages (ms) of one stage; the first ``skip`` are not kept (start-up)."""

    def __init__(self, maxlen: int = 20000, skip: int = 10):
        self._values: deque[float] = deque(maxlen=maxlen)
        self._stamps: deque[int] = deque(maxlen=maxlen)
        self._skip = skip

    def add(self, ms: float, stamp_ns: int = 0) -> None:
        """One age [ms]; ``stamp_ns``: the sensor stamp it belongs to (for the trace)."""
        if self._skip > 0:
            self._skip -= 1
            return
        self._values.append(ms)
        self._stamps.append(stamp_ns)

    def trace(self) -> dict:
        """``{"stamp_ns": [...], "ms": [...]}``: the kept samples, oldest first."""
        return {"stamp_ns": list(self._stamps), "ms": [round(v, 4) for v in self._values]}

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


def write_trace(node: str, stages: dict, directory: str | None = None) -> Path | None:
    """Write ``{stage: AgeStats.trace()}`` to ``<directory>/<node>.json`` (directory default
    ``$BIKE_LATENCY_TRACE``; nothing written, None returned, when neither is set). A trace that
    cannot be written is reported on stderr and None returned: it is a diagnostic, the node's
    stop goes on."""
    directory = directory or os.environ.get(TRACE_ENV)
    if not directory:
        return None
    path = Path(directory) / f"{node}.json"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({k: v.trace() for k, v in stages.items()}))
    except OSError as exc:
        print(f"error: latency trace not written to {path}: {exc}", file=sys.stderr, flush=True)
        return None
    return path


def merge_traces(directory: str | Path, stages) -> dict:
    """Join the traces of a run by sensor stamp.

    ``stages``: ``(name, node, stage)`` in chain order. Returns ``{"stamp_ns": array,
    name: array of ms, ...}`` over the stamps that every stage has (a sample lost anywhere
    drops that cycle). A missing file counts as an empty trace; an unreadable one raises
    ValueError naming it."""
    files: dict = {}   # node -> its trace (each file read once)
    cols = []
    for _name, node, stage in stages:
        if node not in files:
            path = Path(directory) / f"{node}.json"
            try:
                files[node] = json.loads(path.read_text()) if path.exists() else {}
            except ValueError as exc:   # truncated (a killed node) or not JSON
                raise ValueError(f"{path}: not a latency trace ({exc})") from exc
        try:
            tr = files[node].get(stage, {})
        except AttributeError as exc:   # JSON, but not ours
            raise ValueError(f"{Path(directory) / f'{node}.json'}: not a latency trace") from exc
        cols.append(dict(zip(tr.get("stamp_ns", []), tr.get("ms", []), strict=True)))
    common = sorted(set.intersection(*(set(c) for c in cols))) if cols else []
    out: dict = {"stamp_ns": np.asarray(common, dtype=np.int64)}
    for (name, _node, _stage), c in zip(stages, cols, strict=True):
        out[name] = np.asarray([c[k] for k in common], float)
    return out
