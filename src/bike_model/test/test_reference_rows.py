"""Trajectory.reference_rows (what the path publisher sends): time-indexed poses, closed tracks
repeat the first pose."""

import numpy as np
import pytest

from bike_model.track import load_track


def reference_rows(track, v, ts):
    return track.reference_rows(v, ts)


def test_open_track_rows_are_time_indexed_reference_points():
    track = load_track("short")
    v, ts = 14 / 3.6, 0.1
    rows = reference_rows(track, v, ts)
    assert np.allclose(rows[:, 0], np.arange(len(rows)) * ts)  # stamps k * Ts
    step = np.hypot(*np.diff(rows[:, 2:4], axis=0).T)
    assert np.median(step) == pytest.approx(v * ts, rel=0.02)  # one every v Ts metres
    assert np.allclose(rows[0, 2:4], track.xy[0])
    assert not np.allclose(rows[0, 2:4], rows[-1, 2:4])


def test_closed_track_repeats_the_first_pose_with_continuous_heading():
    track = load_track("gokart")
    rows = reference_rows(track, 4.0, 0.1)
    assert np.allclose(rows[-1, 2:4], rows[0, 2:4])
    assert rows[-1, 0] == pytest.approx(rows[-2, 0] + 0.1)
    dpsi = abs(rows[-1, 1] - rows[-2, 1])
    assert dpsi < 0.5  # no 2 pi jump at the seam
    assert np.isfinite(rows[:, 1]).all()
