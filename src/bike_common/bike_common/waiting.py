"""Waiting for a condition with a timeout (tests, probes and start-up code), never for a fixed
time: the condition is polled every ``interval`` seconds until it holds or ``timeout`` runs out.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


def wait_until(condition: Callable[[], T], timeout: float, interval: float = 0.005,
               what: str = "") -> T:
    """The first truthy value of ``condition()``; ``TimeoutError`` naming ``what`` (or the
    condition) when none came within ``timeout`` seconds. ``condition`` is called at least
    once, also with ``timeout`` <= 0."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        left = deadline - time.monotonic()
        if left <= 0:
            name = what or getattr(condition, "__name__", "condition")
            raise TimeoutError(f"{name} not met within {timeout:g} s")
        time.sleep(min(interval, left))
