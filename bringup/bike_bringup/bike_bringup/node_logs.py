"""The nodes' own summaries in their logs (the JSON line each node prints at its exit)."""

from __future__ import annotations

import json
from pathlib import Path


def node_summary(log_path: str | Path, name: str) -> dict | None:
    """The JSON of the last ``<name> summary {...}`` line a node printed at exit, or None."""
    path = Path(log_path)
    if not path.exists():
        return None
    found = None
    key = f"{name} summary "
    for line in path.read_text(errors="replace").splitlines():
        i = line.find(key)
        if i >= 0:
            try:
                found = json.loads(line[i + len(key):])
            except ValueError:
                continue
    return found
