"""Reference extraction for the MPC: the sample's reference point, the ``Hp - 1`` following
ones, and their transformation into the bike frame (Eq. 22).

The reference points are ``Trajectory.reference_points(v, Ts)``: rows ``[psi_r, x_r, y_r]``,
one every ``v Ts`` metres, i.e. where a bike riding at the nominal speed is at each sample.

Index of "the reference point for this sample"
    ``reference_mode="time"`` (the paper, default): ``k = round((t - t0) / Ts) + offset``,
    ``t0`` the time of the first step on the path. The reference moves at the nominal speed
    whatever the bike does. ``reference_mode="nearest"``: ``k`` = nearest point to the bike
    (searched in a window around the previous index, so a self-crossing track cannot make it
    jump) plus ``nearest_lookahead``; robust when the bike lags, but it no longer imposes a
    schedule (and ``Eq. 24``'s time-aligned comparison loses its meaning).

Row ``j`` (``j = 0..Hp-1``) of the extracted reference is point ``k + j``; it is the target of
the predicted output ``y_{j+1}``. So the reference point of sample ``k`` is where the bike
should be one sample later, consistent with Eq. 24 (bike sample ``k`` against reference
``k - 1``).

Ends and wrap-around
    Open tracks: indices past the last point are held at the last point. Closed tracks:
    indices wrap modulo the number of points; ``laps`` laps make the run (0 = forever) and the
    final point of the run is the track start. Headings are made continuous along the
    horizon (the wrap seam and ``+-pi`` jumps do not produce ``2 pi`` steps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import MpcConfig

__all__ = ["ReferenceExtractor", "Reference", "wrap_angle", "eq22_bike_frame"]

_TWO_PI = 2.0 * math.pi


def wrap_angle(a):
    """Wrap angles to ``(-pi, pi]``."""
    return math.pi - np.mod(math.pi - np.asarray(a, dtype=float), _TWO_PI)


def eq22_bike_frame(ref, x, y, psi, rotation="bike"):
    """Reference points in the bike frame, Eq. 22.

    ::

        dpsi = psi_r - psi
        dx   =  cos(th) (x_r - x) + sin(th) (y_r - y)
        dy   = -sin(th) (x_r - x) + cos(th) (y_r - y)

    with ``th = psi`` (``rotation="bike"``, the rotation into the bike frame) or
    ``th = psi - dpsi`` as printed in the paper (``rotation="eq22_literal"``). The two agree
    when ``dpsi = 0``; the printed form equals ``2 psi - psi_r``, which is the bike frame only
    for a zero heading error, so the bike-frame rotation is the default.

    Parameters
    ----------
    ref : ndarray, shape (n, 3)
        Rows ``[psi_r, x_r, y_r]``; ``psi_r`` continuous along the rows.
    x, y, psi : float
        Bike pose in the map frame.

    Returns
    -------
    ndarray, shape (n, 3)
        Rows ``[dpsi, dx, dy]``; ``dpsi`` of the first row wrapped to ``(-pi, pi]`` and the
        others continuous with it.
    """
    ref = np.asarray(ref, dtype=float)
    dpsi = ref[:, 0] - psi
    dpsi = dpsi + (wrap_angle(dpsi[0]) - dpsi[0])  # shift all by the same multiple of 2 pi
    ex = ref[:, 1] - x
    ey = ref[:, 2] - y
    if rotation == "bike":
        c, s = math.cos(psi), math.sin(psi)
    else:
        th = psi - dpsi
        c, s = np.cos(th), np.sin(th)
    out = np.empty((ref.shape[0], 3))
    out[:, 0] = dpsi
    out[:, 1] = c * ex + s * ey
    out[:, 2] = -s * ex + c * ey
    return out


@dataclass
class Reference:
    """One extraction.

    Attributes
    ----------
    r : ndarray, shape (Hp, 5)
        Output references ``[dpsi, dx, dy, 0, 0]`` for ``y_1..y_Hp`` (Eq. 22).
    points : ndarray, shape (Hp, 3)
        The same points in the map frame, ``[psi_r, x_r, y_r]``.
    index : int
        Unwrapped index of the sample's reference point (laps counted on closed tracks).
    at_end : bool
        The final point of the run is inside the horizon.
    held : ndarray of bool, shape (Hp,)
        Rows past the final point (held at it).
    """

    r: np.ndarray
    points: np.ndarray
    index: int
    at_end: bool
    held: np.ndarray


class ReferenceExtractor:
    """Reference points of a path at one nominal speed, and the per-step extraction.

    Parameters
    ----------
    points : ndarray, shape (M, 3)
        ``[psi, x, y]`` rows, one every ``v Ts`` metres (``Trajectory.reference_points``).
    closed : bool
        Closed track: indices wrap around.
    config : MpcConfig
    laps : int
        Laps of a closed track that make the run (0: endless). Ignored for open tracks.
    spacing : float, optional
        Arc length between points (``v Ts``), used for ``progress``; measured if omitted.
    """

    def __init__(self, points, closed: bool, config: MpcConfig, laps: int = 1,
                 spacing: float | None = None):
        pts = np.array(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
            raise ValueError(f"reference points must have shape (M>=2, 3), got {pts.shape}")
        if not np.isfinite(pts).all():
            raise ValueError("reference points contain NaN or Inf")
        if closed and np.hypot(*(pts[-1, 1:] - pts[0, 1:])) < 1e-9:
            pts = pts[:-1]  # a duplicated closing point would be visited twice per lap
        # continuous heading along the array (and across the seam of a closed track: the
        # lap offset is added per lap)
        pts[:, 0] = np.unwrap(pts[:, 0])
        self.points = pts
        self.M = pts.shape[0]
        self.closed = bool(closed)
        self.laps = int(laps) if closed else 1
        if self.closed:
            d_seam = pts[0, 0] - pts[-1, 0]
            self._lap_dpsi = pts[-1, 0] - pts[0, 0] + float(wrap_angle(d_seam))
        else:
            self._lap_dpsi = 0.0
        seg = np.hypot(np.diff(pts[:, 1]), np.diff(pts[:, 2]))
        self.spacing = float(spacing) if spacing else float(np.median(seg))
        #: arc length [m] from the first point to each point
        self.cum_s = np.concatenate([[0.0], np.cumsum(seg)])
        #: length of one lap [m] (a closed track's includes the seam back to the start)
        self.lap_length = float(self.cum_s[-1]) + (
            float(np.hypot(*(pts[0, 1:] - pts[-1, 1:]))) if self.closed else 0.0)
        self.config = config
        self.Hp = config.Hp
        self._j = np.arange(config.Hp)
        self._win = np.arange(-config.search_window, config.search_window + 1)
        self._no_held = np.zeros(config.Hp, dtype=bool)
        self._no_held.flags.writeable = False
        # last index of the run (unwrapped); None: endless
        if self.closed:
            self.end_index = self.laps * self.M if self.laps > 0 else None
        else:
            self.end_index = self.M - 1
        self.reset()

    # -----------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the time origin and the last index (a new run)."""
        self.t0: float | None = None
        self.last_index: int | None = None
        self.at_end = False

    def _rows(self, idx: np.ndarray) -> np.ndarray:
        """Map-frame rows for unwrapped indices (held at the end; lap heading offsets)."""
        if self.end_index is not None:
            idx = np.minimum(idx, self.end_index)
        idx = np.maximum(idx, 0)
        if not self.closed:
            return self.points[idx]
        lap, i = np.divmod(idx, self.M)
        rows = self.points[i].copy()
        rows[:, 0] += lap * self._lap_dpsi
        return rows

    def nearest(self, x: float, y: float, around: int | None = None) -> int:
        """Unwrapped index of the nearest reference point.

        Searched in ``around +- search_window`` when ``around`` is given (cheap, and no
        jumps to another branch of a self-crossing track), else over all points (the first
        lap of a closed track).
        """
        if around is None:
            d2 = (self.points[:, 1] - x) ** 2 + (self.points[:, 2] - y) ** 2
            return int(np.argmin(d2))
        W = self.config.search_window
        lo = max(around - W, 0)
        hi = around + W + 1
        if self.end_index is not None:
            hi = min(hi, self.end_index + 1)
        if lo >= hi:
            return int(around)
        if not self.closed or (lo // self.M == (hi - 1) // self.M):
            i0 = lo % self.M if self.closed else lo
            d = self.points[i0:i0 + hi - lo, 1:] - (x, y)
            return lo + int(np.argmin(np.einsum("ij,ij->i", d, d)))
        idx = around + self._win
        if self.end_index is not None:
            idx = idx[(idx >= 0) & (idx <= self.end_index)]
        else:
            idx = idx[idx >= 0]
        if idx.size == 0:
            return int(around)
        pts = self.points[idx % self.M] if self.closed else self.points[idx]
        d2 = (pts[:, 1] - x) ** 2 + (pts[:, 2] - y) ** 2
        return int(idx[np.argmin(d2)])

    def arc_length(self, k: int) -> float:
        """Arc length [m] along the path to the unwrapped index ``k`` (laps counted on a
        closed track; held at the ends of an open one)."""
        if self.closed:
            lap, i = divmod(max(k, 0), self.M)
            return lap * self.lap_length + float(self.cum_s[i])
        return float(self.cum_s[min(max(k, 0), self.M - 1)])

    def anchor(self, t: float, x: float, y: float) -> int:
        """Set the time origin so that the reference index at time ``t`` is the point nearest
        to (x, y) (then it advances one point per Ts, plus ``reference_offset``); the index.

        On a closed track a nearest point in the second half of the lap is behind the start
        line: the run starts at index 0 instead of counting a lap done."""
        k = self.nearest(x, y)
        if self.closed and k > self.M // 2:
            k = 0
        self.t0 = t - k * self.config.Ts
        return k

    def index(self, t: float, x: float, y: float) -> int:
        """Unwrapped index of the sample's reference point (time or nearest mode)."""
        cfg = self.config
        if cfg.reference_mode == "time":
            if self.t0 is None:
                self.t0 = float(t)
            k = int(math.floor((t - self.t0) / cfg.Ts + 0.5)) + cfg.reference_offset
        else:
            k = self.nearest(x, y, self.last_index) + cfg.nearest_lookahead
        k = max(k, 0)
        if self.end_index is not None:
            k = min(k, self.end_index)
        self.last_index = k if cfg.reference_mode == "time" else max(k - cfg.nearest_lookahead, 0)
        return k

    def _window_rows(self, k: int) -> np.ndarray:
        """Map-frame rows ``k .. k+Hp-1``: a view of ``points`` when the window neither
        reaches past the end of the run nor crosses the seam of a closed track."""
        M, Hp = self.M, self.Hp
        end = self.end_index
        if k >= 0 and (end is None or k + Hp - 1 <= end):
            if not self.closed:
                return self.points[k:k + Hp]
            lap, i = divmod(k, M)
            if i + Hp <= M and lap == 0:
                return self.points[i:i + Hp]
        return self._rows(k + self._j)

    def extract(self, t: float, x: float, y: float, psi: float) -> Reference:
        """Reference of this sample: points ``k .. k+Hp-1`` in the bike frame (Eq. 22).

        Returns
        -------
        Reference
        """
        k = self.index(t, x, y)
        rows = self._window_rows(k)
        r = np.zeros((self.Hp, 5))
        if self.config.frame_rotation == "bike":
            # Eq. 22 in the bike frame: [dx, dy] = R(-psi) [x_r - x, y_r - y]
            c, s = math.cos(psi), math.sin(psi)
            d0 = float(rows[0, 0]) - psi
            shift = (math.pi - ((math.pi - d0) % _TWO_PI)) - d0 - psi
            np.add(rows[:, 0], shift, out=r[:, 0])
            np.matmul(rows[:, 1:] - (x, y), np.array(((c, -s), (s, c))), out=r[:, 1:3])
        else:
            r[:, :3] = eq22_bike_frame(rows, x, y, psi, self.config.frame_rotation)
        end = self.end_index
        last = k + self.Hp - 1
        if end is None:
            held = self._no_held
        elif last > end:
            held = (k + self._j) > end
        else:
            held = self._no_held
        at_end = end is not None and last >= end
        self.at_end = at_end
        return Reference(r=r, points=rows, index=k, at_end=at_end, held=held)

    # -----------------------------------------------------------------------------------
    def end_point(self) -> np.ndarray | None:
        """``[psi, x, y]`` of the final point of the run (None for an endless run)."""
        if self.end_index is None:
            return None
        return self._rows(np.array([self.end_index]))[0]

    def goal_reached(self, x: float, y: float) -> bool:
        """Within ``goal_radius`` of the final point, or past its finish line, while the
        final point is inside the horizon of the last extraction (so the start of a closed
        track, which is also its finish, does not count at the start).

        The finish line passes through the final point, normal to the final heading; it
        counts when crossed within ``goal_lateral_tol`` of the point.
        """
        end = self.end_point()
        if end is None or not self.at_end:
            return False
        ex, ey = x - end[1], y - end[2]
        if ex * ex + ey * ey <= self.config.goal_radius ** 2:
            return True
        c, s = math.cos(end[0]), math.sin(end[0])
        along = c * ex + s * ey
        lateral = -s * ex + c * ey
        return along >= 0.0 and abs(lateral) <= self.config.goal_lateral_tol

    def tracking_errors(self, x: float, y: float, psi: float, around: int):
        """Cross-track and heading error to the nearest reference point near ``around``.

        Returns
        -------
        cross_track : float
            Signed lateral distance, positive when the path is to the bike's left:
            ``(p_path - p_bike) . n_path`` with ``n_path = [-sin psi_p, cos psi_p]``.
        heading_err : float
            ``psi_path - psi`` wrapped to ``(-pi, pi]``.
        progress : float
            Arc length of the nearest point, m (laps included).
        """
        i = self.nearest(x, y, around)
        j = min(max(i, 0), self.end_index) if self.end_index is not None else max(i, 0)
        if self.closed:
            lap, jj = divmod(j, self.M)
            p_psi, px, py = self.points[jj].tolist()
            p_psi += lap * self._lap_dpsi
        else:
            p_psi, px, py = self.points[j].tolist()
        c, s = math.cos(p_psi), math.sin(p_psi)
        cross = -s * (px - x) + c * (py - y)
        d = p_psi - psi
        head = math.pi - ((math.pi - d) % _TWO_PI)
        return cross, head, i * self.spacing
