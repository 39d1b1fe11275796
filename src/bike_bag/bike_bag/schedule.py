"""Replay timing: which recorded messages to play and when (no rclpy import).

A recording's messages have log times ``t`` [ns]. With the playback window starting at the
recorded time ``w0`` (first message + ``start``) and a rate ``r``, the message is published
at the wall-clock offset ``(t - w0) / r`` from the start of playback; ``/clock`` carries the
recorded time ``w0 + r * elapsed`` at ``clock_hz`` ticks (and right before every message, so a
subscriber never sees a message stamped ahead of the clock). :func:`play` is the loop, with the
clock, sleep and publish functions injected so that the schedule is tested without ROS.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass


@dataclass(frozen=True)
class Window:
    """The recorded time window ``[start_ns, end_ns]`` to play."""

    start_ns: int
    end_ns: int

    @property
    def span_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / 1e9


def window(first_ns: int, last_ns: int, start_s: float = 0.0,
           duration_s: float | None = None) -> Window:
    """The window of a recording spanning ``first_ns .. last_ns``: skip ``start_s`` seconds,
    play at most ``duration_s`` seconds (None: to the end)."""
    if start_s < 0:
        raise ValueError(f"--start must be >= 0, got {start_s}")
    if duration_s is not None and duration_s <= 0:
        raise ValueError(f"--duration must be > 0, got {duration_s}")
    w0 = first_ns + int(round(start_s * 1e9))
    w1 = last_ns if duration_s is None else min(last_ns, w0 + int(round(duration_s * 1e9)))
    return Window(w0, w1)


@dataclass(frozen=True)
class Schedule:
    """Map recorded log times to wall-clock offsets of the playback and back."""

    window: Window
    rate: float = 1.0

    def __post_init__(self):
        if not self.rate > 0:
            raise ValueError(f"--rate must be > 0, got {self.rate}")

    def offset_s(self, log_ns: int) -> float:
        """Wall-clock seconds after the start of playback at which ``log_ns`` is published."""
        return (log_ns - self.window.start_ns) / 1e9 / self.rate

    def log_time_at(self, elapsed_s: float) -> int:
        """The recorded time [ns] reached ``elapsed_s`` wall seconds into playback."""
        return self.window.start_ns + int(round(elapsed_s * self.rate * 1e9))

    @property
    def duration_s(self) -> float:
        """Wall-clock length of one pass."""
        return self.window.span_s / self.rate

    def contains(self, log_ns: int) -> bool:
        return self.window.start_ns <= log_ns <= self.window.end_ns


@dataclass
class PlayStats:
    published: int = 0
    clock_ticks: int = 0
    late_max_s: float = 0.0
    wall_s: float = 0.0


def play(messages: Iterable[tuple[str, int, bytes]], schedule: Schedule,
         publish: Callable[[str, bytes], None],
         publish_clock: Callable[[int], None] | None = None, clock_hz: float = 100.0,
         now: Callable[[], float] = time.monotonic,
         sleep: Callable[[float], None] = time.sleep,
         should_stop: Callable[[], bool] = lambda: False) -> PlayStats:
    """Publish ``(topic, log_ns, data)`` in log-time order at their scheduled offsets.

    Messages outside the schedule's window are skipped. ``publish_clock(log_ns)`` (if given)
    is called every ``1 / clock_hz`` wall seconds and right before each message. Returns the
    counts, the largest lateness and the wall time of the pass.
    """
    stats = PlayStats()
    t0 = now()
    period = 1.0 / clock_hz if publish_clock is not None and clock_hz > 0 else None
    next_tick = 0.0
    last_clock = None

    def tick(log_ns: int) -> None:
        nonlocal last_clock
        if last_clock is None or log_ns > last_clock:
            publish_clock(log_ns)
            last_clock = log_ns
            stats.clock_ticks += 1

    def wait_until(offset: float) -> bool:
        nonlocal next_tick
        while True:
            if should_stop():
                return False
            elapsed = now() - t0
            if period is not None and next_tick <= min(offset, elapsed):
                tick(schedule.log_time_at(next_tick))
                next_tick += period
                continue
            if elapsed >= offset:
                return True
            wake = offset if period is None else min(offset, next_tick)
            sleep(min(max(0.0, wake - elapsed), 0.05))

    if period is not None:
        tick(schedule.window.start_ns)
        next_tick = period
    for topic, log_ns, data in messages:
        if not schedule.contains(log_ns):
            if log_ns > schedule.window.end_ns:
                break
            continue
        offset = schedule.offset_s(log_ns)
        if not wait_until(offset):
            break
        stats.late_max_s = max(stats.late_max_s, now() - t0 - offset)
        if period is not None:
            tick(log_ns)
        publish(topic, data)
        stats.published += 1
    stats.wall_s = now() - t0
    return stats
