"""Run metrics: MSE Eq. 24, Hausdorff distance Eq. 25, cross-track error, completion."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["mse_eq24", "hausdorff", "hausdorff_ridden", "cross_track", "reached_goal",
           "RunMetrics", "evaluate_run"]


def _xy(a, name):
    arr = np.asarray(a, dtype=float)
    if arr.ndim != 2 or arr.shape[1] < 2 or len(arr) == 0:
        raise ValueError(f"{name} must have shape (N, 2), got {arr.shape}")
    return arr[:, :2]


def mse_eq24(bike_xy, ref_xy, Ts, t):
    """Mean squared error of Eq. 24.

    ``MSE = sum_{k=0}^{N} ||x_k^bike - x_{k-1}^ref||^2 Ts / t``

    ``bike_xy[k]`` and ``ref_xy[k]`` are sampled at the same instants ``k Ts`` (the reference
    point handed to the MPC at step ``k``); bike sample ``k`` is compared with reference
    ``k - 1`` because the reference is ahead of the bike. The ``k = 0`` term has no previous
    reference and uses ``x_{-1}^ref := x_0^ref``. Sequences of unequal length are cut to the
    shorter. Units: m^2 (the paper quotes it in cm).

    Parameters
    ----------
    Ts : float
        Sampling time (0.1 s in the paper).
    t : float
        Run time from start to goal, s.
    """
    b = _xy(bike_xy, "bike_xy")
    r = _xy(ref_xy, "ref_xy")
    if not t > 0:
        raise ValueError("t must be > 0")
    n = min(len(b), len(r))
    b, r = b[:n], r[:n]
    r_prev = np.vstack([r[:1], r[:-1]])
    d2 = np.sum((b - r_prev) ** 2, axis=1)
    return float(d2.sum() * Ts / t)


def hausdorff(a_xy, b_xy):
    """Hausdorff distance Eq. 25 (m):
    ``max(sup_a inf_b d(a, b), sup_b inf_a d(a, b))``, via
    ``scipy.spatial.distance.directed_hausdorff``."""
    from scipy.spatial.distance import directed_hausdorff

    a = _xy(a_xy, "a_xy")
    b = _xy(b_xy, "b_xy")
    return float(max(directed_hausdorff(a, b)[0], directed_hausdorff(b, a)[0]))


def hausdorff_ridden(path, traj) -> float:
    """Eq. 25 between the ridden path and the part of the track it covers: from where the
    path begins (a recording that starts after the bike started rolling) to where the bike
    ended (the goal counts within ``goal_radius``, so the last metre of the track is not
    ridden; after a fall, the track up to the fall)::

        d_H(A, B) = max(sup_a inf_b |a - b|, sup_b inf_a |a - b|)
    """
    path = _xy(path, "path")
    _, s_end, _ = traj.project(path[-1:])
    s_end = float(np.asarray(s_end).ravel()[0])
    if traj.closed and len(path) > 10:
        # a completed lap ends near s = 0 (or just below the length)
        _, s_mid, _ = traj.project(path[len(path) // 2:len(path) // 2 + 1])
        if s_end < 0.25 * traj.length and float(np.asarray(s_mid).ravel()[0]) > s_end:
            s_end = traj.length if np.hypot(*(path[-1] - traj.xy[0])) < 5.0 else s_end
    _, s_start, _ = traj.project(path[:1])
    s_start = float(np.asarray(s_start).ravel()[0])
    if s_start > s_end or (traj.closed and s_start > 0.5 * traj.length):
        s_start = 0.0  # a lap across the start line: keep the track from 0
    keep = (traj.s <= s_end + 1e-9) & (traj.s >= s_start - 1e-9)
    ref = traj.xy[keep] if keep.sum() >= 2 else traj.xy[:2]
    return float(hausdorff(path, ref))


def cross_track(path_xy, traj):
    """RMS and max of the absolute cross-track error of ``path_xy`` against ``traj`` (m)."""
    p = _xy(path_xy, "path_xy")
    _, _, d = traj.project(p)
    return float(np.sqrt(np.mean(d**2))), float(np.abs(d).max())


def reached_goal(path_xy, traj, tol_m=2.0, min_progress=0.9):
    """True if the path came within ``tol_m`` of the goal after covering ``min_progress`` of the
    track (open: ``traj.goal`` is the last point; closed: one lap back at the start)."""
    p = _xy(path_xy, "path_xy")
    goal = traj.goal
    near = np.hypot(p[:, 0] - goal[0], p[:, 1] - goal[1]) <= tol_m
    if not near.any():
        return False
    _, s, _ = traj.project(p)
    if traj.closed:
        # progress along the lap, tolerant of the start wrap: unwrap s
        ds = np.diff(s)
        ds = np.where(ds < -0.5 * traj.length, ds + traj.length, ds)
        ds = np.where(ds > 0.5 * traj.length, ds - traj.length, ds)
        prog = np.concatenate([[0.0], np.cumsum(ds)])
    else:
        prog = s
    return bool(np.any(near & (prog >= min_progress * traj.length)))


@dataclass
class RunMetrics:
    """Result of one closed-loop run (SI units)."""

    completed: bool
    fell: bool
    mse: float
    hausdorff_m: float
    cross_track_rms_m: float
    sim_time_s: float
    wall_time_s: float
    cross_track_max_m: float = math.nan

    def to_dict(self) -> dict:
        return asdict(self)


def evaluate_run(bike_xy, ref_xy, traj, Ts, fell, sim_time_s, wall_time_s=math.nan,
                 goal_tol_m=2.0) -> RunMetrics:
    """All metrics of a run: Eq. 24 (``t = sim_time_s``), Eq. 25 against the trajectory
    samples, cross-track RMS/max, completion (goal reached and not fallen)."""
    rms, mx = cross_track(bike_xy, traj)
    done = (not fell) and reached_goal(bike_xy, traj, goal_tol_m)
    return RunMetrics(
        completed=bool(done),
        fell=bool(fell),
        mse=mse_eq24(bike_xy, ref_xy, Ts, sim_time_s),
        hausdorff_m=hausdorff(bike_xy, traj.xy),
        cross_track_rms_m=rms,
        sim_time_s=float(sim_time_s),
        wall_time_s=float(wall_time_s),
        cross_track_max_m=mx,
    )
