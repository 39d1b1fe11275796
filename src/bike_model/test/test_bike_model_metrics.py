import math

import numpy as np
import pytest

from bike_model.metrics import (
    RunMetrics,
    cross_track,
    evaluate_run,
    hausdorff,
    mse_eq24,
    reached_goal,
)
from bike_model.trajectory import Trajectory


def test_mse_eq24_hand_computed():
    ref = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    bike = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 0.0], [2.0, 2.0]])
    # k=0: vs ref0 -> 0; k=1: vs ref0 -> 1; k=2: vs ref1 -> 0; k=3: vs ref2 -> 4
    assert mse_eq24(bike, ref, Ts=0.1, t=0.5) == pytest.approx((0 + 1 + 0 + 4) * 0.1 / 0.5)
    # a bike exactly one sample behind the reference has zero error
    assert mse_eq24(ref[:-1], ref[1:], 0.1, 1.0) == pytest.approx(
        1.0 * 0.1 / 1.0)  # only the k=0 term (x_-1 := x_0) is non-zero
    # bike on the reference: k=1, 2 compare with the point 1 m behind
    assert mse_eq24(ref[1:], ref[1:], 0.1, 1.0) == pytest.approx(2 * 0.1)


def test_hausdorff_hand_computed():
    a = np.array([[0.0, 0.0], [1.0, 0.0]])
    b = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 3.0]])
    # directed(a->b) = 0, directed(b->a) = 3
    assert hausdorff(a, b) == pytest.approx(3.0)
    assert hausdorff(b, a) == pytest.approx(3.0)
    assert hausdorff(a, a) == 0.0


def test_cross_track_and_goal():
    t = Trajectory.from_points([[0, 0], [10, 0]], ds=0.1)
    path = np.array([[1.0, 0.5], [5.0, -1.0], [9.0, 0.5]])
    rms, mx = cross_track(path, t)
    assert rms == pytest.approx(math.sqrt((0.25 + 1 + 0.25) / 3))
    assert mx == pytest.approx(1.0)
    assert reached_goal(np.array([[0, 0], [5, 0], [9.5, 0.3]]), t, tol_m=1.0)
    assert not reached_goal(np.array([[0, 0], [5, 0]]), t, tol_m=1.0)


def test_goal_closed_needs_a_lap():
    th = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    t = Trajectory.from_points(np.column_stack([10 * np.cos(th), 10 * np.sin(th)]), closed=True)
    half = np.column_stack([10 * np.cos(th[:50]), 10 * np.sin(th[:50])])
    assert not reached_goal(half, t)
    th2 = np.linspace(0, 2 * np.pi, 200)
    full = np.column_stack([10 * np.cos(th2), 10 * np.sin(th2)])
    assert reached_goal(full, t)


def test_evaluate_run_and_dict():
    t = Trajectory.from_points([[0, 0], [10, 0]], ds=0.1)
    bike = np.column_stack([np.linspace(0, 10, 11), np.full(11, 0.2)])
    ref = np.column_stack([np.linspace(1, 11, 11), np.zeros(11)])
    m = evaluate_run(bike, ref, t, Ts=0.1, fell=False, sim_time_s=1.0, wall_time_s=0.1)
    assert isinstance(m, RunMetrics) and m.completed and not m.fell
    assert m.cross_track_rms_m == pytest.approx(0.2)
    # traj samples every 0.1 m vs bike samples every 1 m: worst is 0.5 m along, 0.2 across
    assert m.hausdorff_m == pytest.approx(math.hypot(0.5, 0.2))
    assert m.mse == pytest.approx((1 + 0.04 + 10 * 0.04) * 0.1)
    d = m.to_dict()
    assert set(d) >= {"completed", "fell", "mse", "hausdorff_m", "cross_track_rms_m",
                      "sim_time_s", "wall_time_s"}
    assert not evaluate_run(bike, ref, t, 0.1, True, 1.0).completed


def test_hausdorff_ridden_covers_only_the_ridden_part_of_the_track():
    from bike_model.metrics import hausdorff_ridden
    from bike_model.trajectory import Trajectory

    traj = Trajectory.from_points(np.column_stack([np.linspace(0, 100, 11), np.zeros(11)]))
    # ridden from x = 10 to x = 60 at 0.2 m lateral offset: the unridden ends do not count
    path = np.column_stack([np.linspace(10, 60, 501), np.full(501, 0.2)])
    assert hausdorff_ridden(path, traj) == pytest.approx(0.2, abs=0.11)
    # whereas Eq. 25 against the whole track is dominated by the 40 m not ridden
    from bike_model.metrics import hausdorff

    assert hausdorff(path, traj.xy) > 39.0
