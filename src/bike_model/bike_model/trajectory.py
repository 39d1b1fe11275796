"""Reference trajectories: arc-length resampled paths with heading and curvature.

Coordinates are ``map`` ENU metres (x east, y north); ``psi`` is the path heading from +x
counter-clockwise (unwrapped), ``kappa`` the signed curvature (> 0 turning left), ``s`` the
arc length from the first point. A closed trajectory does not repeat its first point.
Built from primitives by :mod:`bike_model.track_builder`, read from files by
:mod:`bike_model.track_files`, looked up by name or path by :func:`bike_model.track.load_track`.
"""

from __future__ import annotations

import math

import numpy as np

_DUP_TOL = 1e-6  # m: consecutive points closer than this are one point
#: from_points averages the spline curvature over this length: an interpolating cubic spline
#: rings (overshoots ~10-15 % over a few knots) where the input's curvature steps, e.g. at a
#: straight-to-arc joint of densely sampled data; the average removes most of it and leaves
#: smooth curvature (circles, sparse OSM ways) unchanged.
_KAPPA_WINDOW_M = 1.0


def _smooth(k, w, closed):
    if w < 2 or len(k) < 3:
        return k
    w |= 1  # odd window, centred
    if w > len(k):
        w = len(k) if len(k) % 2 else len(k) - 1
    half = w // 2
    if closed:
        ext = np.concatenate([k[-half:], k, k[:half]])
    else:
        ext = np.concatenate([np.full(half, k[0]), k, np.full(half, k[-1])])
    return np.convolve(ext, np.ones(w) / w, mode="valid")


class TrackError(ValueError):
    """Bad track input; the message is one line."""


# --------------------------------------------------------------------------- Trajectory
class Trajectory:
    """A path resampled uniformly in arc length.

    Build with :meth:`from_points` (arbitrary polylines, interpolated by a parametric cubic
    spline) or :meth:`from_samples` (exact samples, e.g. from :class:`TrackBuilder`).

    Attributes
    ----------
    xy : ndarray (N, 2)
    s : ndarray (N,)
        Arc length of each sample; uniform spacing ``ds_actual``.
    psi : ndarray (N,)
        Heading, unwrapped.
    kappa : ndarray (N,)
        Signed curvature (1/m).
    length : float
        Total length (for closed paths including the segment back to the start).
    closed : bool
    name : str
    datum : tuple or None
        ``(lat, lon, alt)`` of the ENU origin when the path came from geodetic data.
    """

    def __init__(self, xy, s, psi, kappa, length, closed, name="", datum=None):
        self.xy = np.ascontiguousarray(xy, dtype=float)
        self.s = np.asarray(s, dtype=float)
        self.psi = np.asarray(psi, dtype=float)
        self.kappa = np.asarray(kappa, dtype=float)
        self.length = float(length)
        self.closed = bool(closed)
        self.name = str(name)
        self.datum = None if datum is None else tuple(float(v) for v in datum)
        self._tree = None

    def __repr__(self):
        kind = "closed" if self.closed else "open"
        return f"Trajectory({self.name!r}, {kind}, length={self.length:.1f} m, n={len(self.s)})"

    @property
    def ds_actual(self) -> float:
        """Uniform sample spacing, m."""
        return float(self.s[1] - self.s[0])

    @property
    def start(self) -> np.ndarray:
        """Start point ``xy[0]``."""
        return self.xy[0].copy()

    @property
    def goal(self) -> np.ndarray:
        """Goal point: the last sample (open) or the start (closed, one lap)."""
        return self.xy[0].copy() if self.closed else self.xy[-1].copy()

    # ------------------------------------------------------------------ builders
    @classmethod
    def from_samples(cls, xy, psi, kappa, closed, name="", datum=None):
        """From exact, uniformly spaced samples (no smoothing)."""
        xy = np.asarray(xy, dtype=float)
        seg = np.hypot(*np.diff(xy, axis=0).T)
        if closed:
            length = float(seg.sum() + np.hypot(*(xy[0] - xy[-1])))
        else:
            length = float(seg.sum())
        n = len(xy)
        s = np.arange(n) * (length / n if closed else length / (n - 1))
        return cls(xy, s, np.unwrap(psi), kappa, length, closed, name, datum)

    @classmethod
    def from_points(cls, xy, closed=False, ds=0.1, name="", datum=None):
        """Resample a polyline by arc length through a parametric cubic spline.

        Parameters
        ----------
        xy : array_like (N, 2)
            Points in metres. Consecutive duplicates are dropped; if the first and last
            points coincide the path is treated as closed.
        closed : bool
            Close the path (periodic spline) even if the end does not repeat the start.
        ds : float
            Target spacing, m (the actual spacing divides the length evenly).

        Raises
        ------
        TrackError
            Empty, one point, NaN/inf, only repeated points, too few points for a closed path.
        """
        from scipy.interpolate import CubicSpline

        try:
            pts = np.asarray(xy, dtype=float)
        except (TypeError, ValueError):
            raise TrackError("track points are not numeric") from None
        if pts.size == 0:
            raise TrackError("track is empty (no points)")
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise TrackError(f"track points must have shape (N, 2), got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            bad = int(np.flatnonzero(~np.isfinite(pts).all(axis=1))[0])
            raise TrackError(f"track point {bad} is not finite (NaN or inf)")
        if len(pts) < 2:
            raise TrackError("track has only one point (need at least 2)")
        if not ds > 0:
            raise TrackError(f"ds must be > 0, got {ds}")
        keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > _DUP_TOL])
        pts = pts[keep]
        if len(pts) < 2:
            raise TrackError("track has only repeated points (one distinct point)")
        if np.hypot(*(pts[-1] - pts[0])) <= _DUP_TOL:
            closed = True
            pts = pts[:-1]
        if closed and len(pts) < 3:
            raise TrackError("closed track needs at least 3 distinct points")
        if closed:
            ctrl = np.vstack([pts, pts[:1]])
        else:
            ctrl = pts
        chord = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ctrl, axis=0).T))])
        if len(ctrl) == 2:
            bc = "natural"
        else:
            bc = "periodic" if closed else "not-a-knot"
        spl = CubicSpline(chord, ctrl, bc_type=bc)
        d1 = spl.derivative(1)
        d2 = spl.derivative(2)
        # arc length s(u) by dense Simpson-like sampling
        n_fine = max(200, int(chord[-1] / min(ds, 0.5) * 8))
        u = np.linspace(0.0, chord[-1], n_fine + 1)
        speed = np.hypot(*d1(u).T)
        s_fine = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(u))])
        length = float(s_fine[-1])
        if closed:
            n = max(3, int(round(length / ds)))
            s = np.arange(n) * (length / n)
        else:
            n = max(2, int(round(length / ds)) + 1)
            s = np.linspace(0.0, length, n)
        us = np.interp(s, s_fine, u)
        p = spl(us)
        dp = d1(us)
        ddp = d2(us)
        psi = np.unwrap(np.arctan2(dp[:, 1], dp[:, 0]))
        sp = np.hypot(dp[:, 0], dp[:, 1])
        kappa = (dp[:, 0] * ddp[:, 1] - dp[:, 1] * ddp[:, 0]) / sp**3
        kappa = _smooth(kappa, int(round(_KAPPA_WINDOW_M / (s[1] - s[0]))), closed)
        return cls(p, s, psi, kappa, length, closed, name, datum)

    # ------------------------------------------------------------------ queries
    def interpolate(self, s_query):
        """``(x, y, psi, kappa)`` arrays at arc lengths ``s_query`` (wrapped if closed,
        clamped to ``[0, length]`` if open). ``psi`` continues across laps (+ total turn)."""
        sq = np.atleast_1d(np.asarray(s_query, dtype=float))
        if self.closed:
            s_ext = np.concatenate([self.s, [self.length]])
            turn = self._total_turn()
            psi_ext = np.concatenate([self.psi, [self.psi[0] + turn]])
            xy_ext = np.vstack([self.xy, self.xy[:1]])
            k_ext = np.concatenate([self.kappa, self.kappa[:1]])
            lap = np.floor(sq / self.length)
            sl = sq - lap * self.length
            x = np.interp(sl, s_ext, xy_ext[:, 0])
            y = np.interp(sl, s_ext, xy_ext[:, 1])
            psi = np.interp(sl, s_ext, psi_ext) + lap * turn
            k = np.interp(sl, s_ext, k_ext)
        else:
            sl = np.clip(sq, 0.0, self.length)
            x = np.interp(sl, self.s, self.xy[:, 0])
            y = np.interp(sl, self.s, self.xy[:, 1])
            psi = np.interp(sl, self.s, self.psi)
            k = np.interp(sl, self.s, self.kappa)
        return x, y, psi, k

    def _total_turn(self) -> float:
        # heading change over one lap: a multiple of 2 pi for a closed curve
        d = self.psi[0] - self.psi[-1]
        last_step = (d + math.pi) % (2 * math.pi) - math.pi
        raw = self.psi[-1] + last_step - self.psi[0]
        return 2 * math.pi * round(raw / (2 * math.pi))

    def reference_points(self, v, Ts, s0=0.0, laps=1):
        """Time-indexed reference for the MPC: rows ``[psi, x, y]``, one every ``v*Ts`` m.

        Starts at arc length ``s0``; open paths stop at the last grid point ``<= length``,
        closed paths run ``laps`` laps (end excluded). ``psi`` is continuous (unwrapped).
        """
        step = float(v) * float(Ts)
        if not step > 0:
            raise ValueError("v * Ts must be > 0")
        end = s0 + laps * self.length if self.closed else self.length
        n = int(math.floor((end - s0) / step + 1e-9)) + (0 if self.closed else 1)
        if self.closed and abs(s0 + n * step - end) > 1e-9 and s0 + n * step < end:
            n += 1
        sq = s0 + step * np.arange(max(n, 1))
        x, y, psi, _ = self.interpolate(sq)
        return np.column_stack([psi, x, y])

    def reference_rows(self, v, Ts):
        """Rows ``[t, psi, x, y]`` of the time-indexed reference (``reference_points`` with
        each point's time ``k Ts``), as the path publisher sends them: a closed path repeats
        its first point at the end, one ``Ts`` later, with the heading continued across the
        seam (that repetition is how subscribers recognise a closed path)."""
        ref = self.reference_points(v, Ts)
        rows = np.column_stack([np.arange(len(ref)) * Ts, ref])
        if self.closed:
            first = rows[0].copy()
            first[0] = len(rows) * Ts
            first[1] = rows[-1, 1] + np.angle(np.exp(1j * (rows[0, 1] - rows[-1, 1])))
            rows = np.vstack([rows, first])
        return rows

    def project(self, points):
        """Vectorised projection of ``points`` (M, 2) onto the path.

        Returns ``(index, s, cross_track)`` arrays: the nearest sample index, the arc length
        of the foot point and the signed cross-track distance (> 0 left of the path).
        """
        from scipy.spatial import cKDTree

        pts = np.atleast_2d(np.asarray(points, dtype=float))
        if self._tree is None:
            self._tree = cKDTree(self.xy)
        _, idx = self._tree.query(pts)
        n = len(self.xy)
        best_s = np.empty(len(pts))
        best_d = np.full(len(pts), np.inf)
        signed = np.empty(len(pts))
        for off in (-1, 0):
            i0 = idx + off
            i1 = i0 + 1
            if self.closed:
                i0 %= n
                i1 %= n
                valid = np.ones(len(pts), dtype=bool)
            else:
                valid = (i0 >= 0) & (i1 < n)
                i0 = np.clip(i0, 0, n - 1)
                i1 = np.clip(i1, 0, n - 1)
            a = self.xy[i0]
            seg = self.xy[i1] - a
            L2 = np.einsum("ij,ij->i", seg, seg)
            L2 = np.where(L2 > 0, L2, 1.0)
            t = np.clip(np.einsum("ij,ij->i", pts - a, seg) / L2, 0.0, 1.0)
            foot = a + seg * t[:, None]
            dvec = pts - foot
            dist = np.hypot(dvec[:, 0], dvec[:, 1])
            better = valid & (dist < best_d)
            sL = np.sqrt(L2)
            cross = (seg[:, 0] * dvec[:, 1] - seg[:, 1] * dvec[:, 0]) / sL
            sval = self.s[i0] + t * sL
            best_d = np.where(better, dist, best_d)
            best_s = np.where(better, sval, best_s)
            signed = np.where(better, np.where(cross >= 0, dist, -dist), signed)
        if self.closed:
            best_s = np.mod(best_s, self.length)
        return idx, best_s, signed

    def nearest(self, x, y):
        """Nearest sample ``index``, foot-point arc length ``s`` and signed cross-track error
        (> 0 when ``(x, y)`` is left of the path)."""
        idx, s, d = self.project([[x, y]])
        return int(idx[0]), float(s[0]), float(d[0])

    def min_radius(self) -> float:
        """Smallest radius of curvature ``1 / max|kappa|`` (inf for a straight line)."""
        k = float(np.abs(self.kappa).max())
        return math.inf if k == 0 else 1.0 / k

    def info(self) -> dict:
        """Summary: name, length, min radius, closed, points, closure gap (m)."""
        gap = float(np.hypot(*(self.xy[-1] - self.xy[0])))
        return {
            "name": self.name,
            "length_m": round(self.length, 3),
            "min_radius_m": round(self.min_radius(), 3),
            "closed": self.closed,
            "points": int(len(self.s)),
            "ds_m": round(self.ds_actual, 4),
            "end_to_start_m": round(gap, 3),
            "datum": list(self.datum) if self.datum else None,
        }
