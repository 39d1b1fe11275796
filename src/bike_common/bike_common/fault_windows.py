"""Fault windows in ride time, for the plants that inject faults (no rclpy).

``bike faults run`` (bike_bringup.faults, docs/safety.md) asks a plant to inject a fault at a
ride time: plant time since the launch rig released the bike. The sim plant node and the
virtual ECU both know that time, so both inject their faults through :class:`FaultSchedule`:
a named window ``[at, at + duration)`` (duration 0: for good), the release taken from the first
sample after the rig lets go, and a count of what each window suppressed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

#: ride times are sums of sample periods: compared with the window's ends within this [s]
#: (a fix at ride time 2.0 computed as 1.9999999999999996 is inside a window from 2.0)
EDGE_S = 1e-9


def in_fault_window(at: float, duration: float, t: float) -> bool:
    """A fault window starting at ``at`` (< 0: none) lasting ``duration`` (0: for good)."""
    return 0.0 <= at <= t + EDGE_S and (duration == 0.0 or t < at + duration - EDGE_S)


@dataclass(frozen=True)
class FaultWindow:
    """``at`` [s] ride time (< 0: no fault), ``duration`` [s] (0: for good)."""

    at: float = -1.0
    duration: float = 0.0

    def __post_init__(self):
        if not (math.isfinite(self.at) and math.isfinite(self.duration)
                and self.duration >= 0.0):
            raise ValueError(f"fault window at {self.at!r} for {self.duration!r}: both finite, "
                             "duration >= 0")

    @property
    def armed(self) -> bool:
        return self.at >= 0.0


@dataclass
class FaultSchedule:
    """Named :class:`FaultWindow` s on the ride clock of one plant.

    ``active(name, t, held)`` is asked with the plant time of every sample that the fault
    could suppress; the first call with ``held`` false fixes the release time. ``on_start``
    is called once per window when it first applies (to log it), and ``counts[name]`` counts
    the samples suppressed.
    """

    windows: dict = field(default_factory=dict)
    on_start: Callable[[str, float, FaultWindow], None] | None = None
    t_release: float | None = None
    counts: dict = field(default_factory=dict)

    def __post_init__(self):
        self.counts = {name: 0 for name in self.windows}

    def ride_time(self, t: float, held: bool) -> float | None:
        """Ride time of plant time ``t`` (None while the rig holds the bike)."""
        if self.t_release is None:
            if held:
                return None
            self.t_release = t
        return t - self.t_release

    def active(self, name: str, t: float, held: bool = False) -> bool:
        w = self.windows.get(name)
        if w is None or not w.armed:
            return False
        rt = self.ride_time(t, held)
        if rt is None or not in_fault_window(w.at, w.duration, rt):
            return False
        if self.counts[name] == 0 and self.on_start is not None:
            self.on_start(name, rt, w)
        self.counts[name] += 1
        return True

    def started(self, name: str) -> bool:
        """The window has applied at least once (a step fault such as a clock jump)."""
        return self.counts.get(name, 0) > 0
