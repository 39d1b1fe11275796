"""bike_common.fault_windows: windows in ride time, release from the first free sample."""

from __future__ import annotations

import math

import pytest

from bike_common.fault_windows import FaultSchedule, FaultWindow, in_fault_window


def test_window_bounds():
    assert not in_fault_window(-1.0, 0.0, 5.0)          # no fault
    assert in_fault_window(2.0, 0.5, 2.0)               # from at ...
    assert in_fault_window(2.0, 0.5, 2.49)
    assert not in_fault_window(2.0, 0.5, 2.5)           # ... for duration
    assert in_fault_window(2.0, 0.0, 1e6)               # 0: for good
    assert not in_fault_window(2.0, 0.0, 1.99)


@pytest.mark.parametrize("at, dur", [(math.nan, 0.0), (1.0, -0.1), (1.0, math.inf)])
def test_bad_windows_are_refused(at, dur):
    with pytest.raises(ValueError):
        FaultWindow(at, dur)


def test_ride_time_starts_at_the_release_and_counts_what_was_suppressed():
    started = []
    sched = FaultSchedule({"imu": FaultWindow(1.0, 0.125), "gnss": FaultWindow()},
                          on_start=lambda n, t, w: started.append((n, round(t, 3))))
    # held by the rig until plant time 3.0: no ride time, no fault
    assert not sched.active("imu", 2.5, held=True)
    assert sched.t_release is None
    samples = [3.0 + k / 64 for k in range(200)]   # 64 Hz (exact in binary) from the release
    hits = [t for t in samples if sched.active("imu", t)]
    assert sched.t_release == 3.0
    assert hits == [4.0 + j / 64 for j in range(8)]   # [1.0, 1.125) of ride time
    assert sched.counts == {"imu": 8, "gnss": 0}
    assert started == [("imu", 1.0)]
    assert not any(sched.active("gnss", t) for t in samples)   # not armed
    assert not sched.active("other", 4.0)
    assert sched.started("imu") and not sched.started("gnss")
