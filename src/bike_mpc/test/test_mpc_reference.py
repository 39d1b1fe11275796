"""Reference extraction (Eq. 22): closed forms, time/nearest indexing, ends, wrap-around."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bike_mpc.config import MpcConfig
from bike_mpc.reference import ReferenceExtractor, eq22_bike_frame, wrap_angle

V, TS = 14.0 / 3.6, 0.1


def _straight(n=50, psi=0.0, step=V * TS):
    s = np.arange(n) * step
    return np.column_stack([np.full(n, psi), s * math.cos(psi), s * math.sin(psi)])


def _circle(R=10.0, step=V * TS):
    n = int(round(2 * math.pi * R / step))
    th = np.arange(n) * 2 * math.pi / n
    # counter-clockwise, start at (0, 0) heading +x
    return np.column_stack([th, R * np.sin(th), R - R * np.cos(th)])


def test_eq22_is_the_rotation_into_the_bike_frame():
    rng = np.random.default_rng(11)
    for _ in range(20):
        x, y = rng.uniform(-50, 50, 2)
        psi = rng.uniform(-math.pi, math.pi)
        ref = np.column_stack([rng.uniform(-3, 3, 6), rng.uniform(-50, 50, (6, 2))])
        ref[:, 0] = np.cumsum(rng.uniform(-0.3, 0.3, 6)) + psi
        w = eq22_bike_frame(ref, x, y, psi)
        Rt = np.array([[math.cos(psi), math.sin(psi)], [-math.sin(psi), math.cos(psi)]])
        np.testing.assert_allclose(w[:, 1:], (ref[:, 1:] - [x, y]) @ Rt.T, atol=1e-12)
        np.testing.assert_allclose(wrap_angle(w[:, 0] - (ref[:, 0] - psi)), 0, atol=1e-12)
        assert abs(w[0, 0]) <= math.pi
        # literal reading (rotation by psi - dpsi) agrees when the heading error is zero
        ref0 = ref.copy()
        ref0[:, 0] = psi
        np.testing.assert_allclose(eq22_bike_frame(ref0, x, y, psi, "eq22_literal"),
                                   eq22_bike_frame(ref0, x, y, psi), atol=1e-12)


def test_heading_error_is_wrapped_and_continuous():
    ref = np.array([[math.pi - 0.05, 1, 0], [math.pi + 0.05, 2, 0], [math.pi + 0.15, 3, 0]])
    w = eq22_bike_frame(ref, 0.0, 0.0, -math.pi + 0.05)  # same physical heading region
    np.testing.assert_allclose(w[:, 0], [-0.1, 0.0, 0.1], atol=1e-12)


def test_time_index_points_and_bike_frame():
    cfg = MpcConfig()
    pts = _straight(60)
    ex = ReferenceExtractor(pts, False, cfg)
    ref = ex.extract(5.0, 0.0, 0.0, 0.0)  # t0 = 5 s
    assert ref.index == cfg.reference_offset == 1
    ref = ex.extract(5.0 + 7 * TS + 0.01, 0.3, -0.2, 0.0)
    k = 7 + cfg.reference_offset
    assert ref.index == k
    np.testing.assert_allclose(ref.points, pts[k:k + cfg.Hp])
    np.testing.assert_allclose(ref.r[:, 1], pts[k:k + cfg.Hp, 1] - 0.3)
    np.testing.assert_allclose(ref.r[:, 2], 0.2)
    np.testing.assert_allclose(ref.r[:, 3:], 0.0)
    assert not ref.at_end and not ref.held.any()


def test_open_track_end_is_held_and_goal_detected():
    cfg = MpcConfig()
    pts = _straight(30)
    ex = ReferenceExtractor(pts, False, cfg)
    ex.extract(0.0, 0.0, 0.0, 0.0)
    assert not ex.goal_reached(pts[-1, 1], 0.0)  # the end is not in the horizon yet
    ref = ex.extract(25 * TS, pts[24, 1], 0.0, 0.0)
    assert ref.index == 26 and ref.at_end
    np.testing.assert_array_equal(ref.held, np.arange(26, 36) > 29)
    np.testing.assert_allclose(ref.points[4:], np.tile(pts[-1], (6, 1)))
    # far past the end in time: every row is the last point
    ref = ex.extract(100.0, pts[-3, 1], 0.0, 0.0)
    assert ref.index == 29
    np.testing.assert_allclose(ref.points, np.tile(pts[-1], (cfg.Hp, 1)))
    assert not ex.goal_reached(pts[-1, 1] - 1.5, 0.0)
    assert ex.goal_reached(pts[-1, 1] - 0.9, 0.2)  # within goal_radius
    assert ex.goal_reached(pts[-1, 1] + 0.5, 1.5)  # crossed the finish line
    assert not ex.goal_reached(pts[-1, 1] + 0.5, 3.0)  # ... but too far to the side


def test_closed_track_wraps_with_continuous_heading():
    cfg = MpcConfig()
    pts = _circle()
    M = len(pts)
    ex = ReferenceExtractor(pts, True, cfg, laps=2)
    assert ex.end_index == 2 * M
    ex.extract(0.0, 0.0, 0.0, 0.0)
    t = (M - 4 - cfg.reference_offset) * TS
    ref = ex.extract(t, pts[-4, 1], pts[-4, 2], pts[-4, 0])
    assert ref.index == M - 4
    idx = (np.arange(M - 4, M - 4 + cfg.Hp)) % M
    np.testing.assert_allclose(ref.points[:, 1:], pts[idx, 1:], atol=1e-12)
    dpsi = np.diff(ref.points[:, 0])
    np.testing.assert_allclose(dpsi, 2 * math.pi / M, atol=1e-9)  # no 2 pi jump at the seam
    assert abs(ref.r[0, 0]) < 1e-9 and not ref.at_end
    # the run ends at the start point after two laps; it is not reached at the start
    assert not ex.goal_reached(0.0, 0.0)
    ref = ex.extract((2 * M - 3) * TS, pts[-3, 1], pts[-3, 2], pts[-3, 0])
    assert ref.at_end and ref.held.sum() == cfg.Hp - 3  # rows 2M-2, 2M-1, 2M (end), held
    assert ex.goal_reached(0.1, 0.0)


def test_closed_track_duplicate_closing_point_is_dropped():
    pts = _circle()
    ex = ReferenceExtractor(np.vstack([pts, pts[:1]]), True, MpcConfig())
    assert ex.M == len(pts)


def test_endless_closed_run_never_ends():
    ex = ReferenceExtractor(_circle(), True, MpcConfig(), laps=0)
    ex.extract(0.0, 0.0, 0.0, 0.0)
    ref = ex.extract(1e4, 0.0, 0.0, 0.0)
    assert ex.end_index is None and not ref.at_end and not ex.goal_reached(0.0, 0.0)


def test_nearest_mode_follows_a_lagging_bike():
    cfg = MpcConfig(reference_mode="nearest", nearest_lookahead=2)
    pts = _straight(200)
    ex = ReferenceExtractor(pts, False, cfg)
    for i, t in [(0, 0.0), (3, 1.0), (10, 5.0), (12, 9.0)]:
        ref = ex.extract(t, pts[i, 1] + 0.05, 0.4, 0.0)  # time does not matter
        assert ref.index == i + 2


def test_nearest_search_window_does_not_jump_branches():
    # a hairpin: the return leg passes 1 m from the outgoing one
    out = _straight(60)
    back = out[::-1].copy()
    back[:, 0] = math.pi
    back[:, 2] = 1.0
    pts = np.vstack([out, back])
    cfg = MpcConfig(reference_mode="nearest", nearest_lookahead=0, search_window=10)
    ex = ReferenceExtractor(pts, False, cfg)
    ex.extract(0.0, 0.0, 0.0, 0.0)
    for i in range(1, 40):
        ref = ex.extract(0.0, pts[i, 1], 0.6, 0.0)  # closer to the return leg laterally
        assert ref.index == i


def test_tracking_errors_signs():
    ex = ReferenceExtractor(_straight(50), False, MpcConfig())
    cross, head, prog = ex.tracking_errors(3.0, -0.5, 0.1, around=5)
    assert cross == pytest.approx(0.5)  # path 0.5 m to the left of the bike
    assert head == pytest.approx(-0.1)
    assert prog == pytest.approx(round(3.0 / (V * TS)) * V * TS)


def test_bad_points_are_rejected():
    with pytest.raises(ValueError):
        ReferenceExtractor(np.zeros((1, 3)), False, MpcConfig())
    bad = _straight(5)
    bad[2, 1] = np.nan
    with pytest.raises(ValueError):
        ReferenceExtractor(bad, False, MpcConfig())


def test_arc_length_open_and_closed():
    # a straight of 50 points every V*TS metres: point k is k*V*TS along (closed form)
    ex = ReferenceExtractor(_straight(50), False, MpcConfig())
    assert ex.arc_length(10) == pytest.approx(10 * V * TS)
    assert ex.arc_length(-3) == 0.0
    assert ex.arc_length(500) == pytest.approx(49 * V * TS)   # held at the end
    # a closed circle: one lap is its circumference (to the chord error of the polygon)
    R = 10.0
    ring = ReferenceExtractor(_circle(R), True, MpcConfig(), laps=0)
    assert ring.lap_length == pytest.approx(2 * math.pi * R, rel=1e-3)
    k = ring.M + 5
    assert ring.arc_length(k) == pytest.approx(ring.lap_length + ring.arc_length(5))


def test_anchor_sets_the_time_origin_at_the_nearest_point():
    cfg = MpcConfig()
    ex = ReferenceExtractor(_straight(50), False, cfg)
    k = ex.anchor(t=7.0, x=12 * V * TS + 0.01, y=0.2)
    assert k == 12
    assert ex.t0 == pytest.approx(7.0 - 12 * cfg.Ts)
    # behind the start line of a closed track: index 0, not a lap done
    ring = ReferenceExtractor(_circle(), True, cfg, laps=1)
    psi, x, y = ring.points[ring.M - 2]
    assert ring.anchor(t=3.0, x=x, y=y) == 0
    assert ring.t0 == 3.0
