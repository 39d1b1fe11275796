"""Reference trajectories: arc-length resampled paths, built-in tracks, file import/export.

Coordinates are ``map`` ENU metres (x east, y north); ``psi`` is the path heading from +x
counter-clockwise (unwrapped), ``kappa`` the signed curvature (> 0 turning left), ``s`` the
arc length from the first point. A closed trajectory does not repeat its first point.

Files (by extension): ``.csv`` (x, y in metres, optional header, ``# datum: lat lon alt``
comment), ``.geojson``/``.json`` (LineString / MultiLineString, the longest), ``.gpx`` (track
points, else route points), ``.osm`` (OpenStreetMap XML: way ``--way ID`` or the longest way).
Geodetic inputs are converted to local ENU about a datum with pymap3d (default: the first
point, altitude 0). A path whose first and last points coincide (an OSM way whose first and
last node are the same) is closed.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass

import numpy as np

__all__ = [
    "TrackError",
    "Trajectory",
    "TrackBuilder",
    "BUILTIN_TRACKS",
    "gokart_track",
    "gokart_builder",
    "short_track",
    "load_track",
    "save_csv",
    "read_geodetic",
]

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


# ------------------------------------------------------------------------ builder
@dataclass
class _Seg:
    kind: str  # "line" or "arc"
    length: float
    radius: float = math.inf
    sign: float = 1.0  # +1 left, -1 right


class TrackBuilder:
    """Turtle-style builder from straight and circular-arc primitives (exact geometry).

    Start pose ``(x0, y0, psi0)``; ``straight(L)``; ``arc(R, angle_rad)`` with ``angle > 0``
    turning left (counter-clockwise). :meth:`end_pose` gives the exact final pose.
    """

    def __init__(self, x0=0.0, y0=0.0, psi0=0.0):
        self.pose0 = (float(x0), float(y0), float(psi0))
        self.segs: list[_Seg] = []

    def straight(self, length):
        if length < 0:
            raise ValueError(f"straight length must be >= 0, got {length}")
        if length > 0:
            self.segs.append(_Seg("line", float(length)))
        return self

    def arc(self, radius, angle):
        if radius <= 0:
            raise ValueError(f"arc radius must be > 0, got {radius}")
        if angle != 0:
            self.segs.append(_Seg("arc", float(radius) * abs(angle), float(radius),
                                  1.0 if angle > 0 else -1.0))
        return self

    @property
    def length(self) -> float:
        return float(sum(sg.length for sg in self.segs))

    @staticmethod
    def _advance(pose, sg, d):
        x, y, psi = pose
        if sg.kind == "line":
            return x + d * math.cos(psi), y + d * math.sin(psi), psi
        k = sg.sign / sg.radius
        dpsi = k * d
        return (x + (math.sin(psi + dpsi) - math.sin(psi)) / k,
                y - (math.cos(psi + dpsi) - math.cos(psi)) / k,
                psi + dpsi)

    def end_pose(self):
        pose = self.pose0
        for sg in self.segs:
            pose = self._advance(pose, sg, sg.length)
        return pose

    def build(self, ds=0.1, closed=False, name="", datum=None) -> Trajectory:
        """Sample uniformly in arc length with exact heading and curvature."""
        L = self.length
        if L <= 0:
            raise TrackError("track builder has no segments")
        if closed:
            n = max(3, int(round(L / ds)))
            s = np.arange(n) * (L / n)
        else:
            n = max(2, int(round(L / ds)) + 1)
            s = np.linspace(0.0, L, n)
        out = np.empty((n, 4))
        pose = self.pose0
        s_start = 0.0
        j = 0
        for i_seg, sg in enumerate(self.segs):
            s_end = s_start + sg.length
            last = i_seg == len(self.segs) - 1
            k = 0.0 if sg.kind == "line" else sg.sign / sg.radius
            while j < n and (s[j] < s_end - 1e-12 or last):
                x, y, psi = self._advance(pose, sg, s[j] - s_start)
                out[j] = (x, y, psi, k)
                j += 1
            pose = self._advance(pose, sg, sg.length)
            s_start = s_end
        t = Trajectory.from_samples(out[:, :2], out[:, 2], out[:, 3], closed, name, datum)
        t.length = L
        t.s = s
        return t


def gokart_track(ds=0.1) -> Trajectory:
    """Built-in go-kart circuit sampled every ~``ds`` m (see :func:`gokart_builder`)."""
    return gokart_builder().build(ds, closed=True, name="gokart")


def gokart_builder() -> TrackBuilder:
    """Primitives of the built-in closed go-kart circuit (~754 m, counter-clockwise),
    starting at the origin heading east on the 275 m main straight.

    Layout: main straight (L1) - wide left 90 deg R 20 - straight (Lv) - wide left 90 deg R 20 -
    50 m - left hairpin 180 deg R 7 - 30 m - right hairpin 180 deg R 7 - 200 m back straight -
    left 20 deg R 40 - 30 m - right 20 deg R 40 - left hairpin 180 deg R 6 back to the start.
    ``L1`` and ``Lv`` are solved so that the circuit closes exactly.
    """
    d20 = math.radians(20.0)

    def make(L1, Lv):
        tb = TrackBuilder()
        tb.straight(L1).arc(20.0, math.pi / 2).straight(Lv).arc(20.0, math.pi / 2)
        tb.straight(50.0).arc(7.0, math.pi).straight(30.0).arc(7.0, -math.pi)
        tb.straight(200.0).arc(40.0, d20).straight(30.0).arc(40.0, -d20)
        tb.arc(6.0, math.pi)
        return tb

    # the end position is affine in (L1, Lv): L1 moves it along +x, Lv along +y
    x0, y0, _ = make(0.0, 0.0).end_pose()
    return make(-x0, -y0)


def short_track(ds=0.1) -> Trajectory:
    """Built-in open short track (~154 m) with a narrow S-curve.

    30 m - left 60 deg R 12 - 15 m - S-curve: left 90 deg R 5.5 then right 90 deg R 5.5 back to
    back - 15 m - right 90 deg R 10 - 20 m - left 60 deg R 8 - 20 m. At 20 km/h the S-curve
    needs ``atan(v^2 / (g R)) = 29.7 deg`` of lean, just inside the MPC's pi/6 limit.
    """
    tb = TrackBuilder()
    tb.straight(30.0).arc(12.0, math.pi / 3).straight(15.0)
    tb.arc(5.5, math.pi / 2).arc(5.5, -math.pi / 2)
    tb.straight(15.0).arc(10.0, -math.pi / 2).straight(20.0).arc(8.0, math.pi / 3)
    tb.straight(20.0)
    return tb.build(ds, closed=False, name="short")


def tuning_track(ds=0.1) -> Trajectory:
    """Built-in open tuning track (~170 m): for tuning controllers only, never for evaluating
    them (evaluation rides ``short`` and ``gokart``; docs/improvements.md).

    25 m - right 75 deg R 9 - 20 m - S-curve: right 90 deg R 6 then left 90 deg R 6 back to
    back - 20 m - left 120 deg R 11 - 15 m - right 45 deg R 15 - 25 m: curves of the radii the
    evaluation tracks have (5.5-20 m), in other orders, directions and lengths.
    """
    tb = TrackBuilder()
    tb.straight(25.0).arc(9.0, -math.radians(75)).straight(20.0)
    tb.arc(6.0, -math.pi / 2).arc(6.0, math.pi / 2)
    tb.straight(20.0).arc(11.0, math.radians(120)).straight(15.0)
    tb.arc(15.0, -math.pi / 4).straight(25.0)
    return tb.build(ds, closed=False, name="tuning")


BUILTIN_TRACKS = {"gokart": gokart_track, "short": short_track, "tuning": tuning_track}


# ---------------------------------------------------------------------- file I/O
def _ext(path) -> str:
    return os.path.splitext(str(path))[1].lower()


def _read_text(path) -> str:
    try:
        with open(path, encoding="utf-8") as fh:
            return fh.read()
    except OSError as exc:
        raise TrackError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise TrackError(f"{path}: not a text file") from None


def _read_csv(path):
    text = _read_text(path)
    datum = None
    rows = []
    header = None
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            body = line[1:].strip()
            if body.lower().startswith("datum"):
                try:
                    vals = [float(v) for v in body.split(":", 1)[1].replace(",", " ").split()]
                    datum = (vals[0], vals[1], vals[2] if len(vals) > 2 else 0.0)
                except (IndexError, ValueError):
                    raise TrackError(f"{path}:{lineno}: bad datum comment") from None
            continue
        cells = [c.strip() for c in line.replace(";", ",").split(",")]
        if header is None and not rows:
            try:
                [float(c) for c in cells[:2]]
            except ValueError:
                header = [c.lower() for c in cells]
                if "x" not in header or "y" not in header:
                    raise TrackError(f"{path}: CSV header must name columns x and y") from None
                continue
        ix, iy = (header.index("x"), header.index("y")) if header else (0, 1)
        try:
            rows.append((float(cells[ix]), float(cells[iy])))
        except (IndexError, ValueError):
            raise TrackError(f"{path}:{lineno}: expected numbers x, y, got {line[:40]!r}") from None
    if not rows:
        raise TrackError(f"{path}: no points")
    return np.array(rows), datum


def _geo_to_xy(latlon, datum, path):
    """(N, 2|3) lat, lon[, alt] -> (N, 2) ENU about ``datum`` (default first point, alt 0)."""
    from .geo import geodetic_to_enu

    ll = np.asarray(latlon, dtype=float)
    if ll.size == 0:
        raise TrackError(f"{path}: no points")
    if not np.all(np.isfinite(ll[:, :2])):
        raise TrackError(f"{path}: a coordinate is not finite (NaN or inf)")
    if np.any(np.abs(ll[:, 0]) > 90) or np.any(np.abs(ll[:, 1]) > 180):
        raise TrackError(f"{path}: latitude/longitude out of range")
    if datum is None:
        datum = (float(ll[0, 0]), float(ll[0, 1]), 0.0)
    e, n, _ = geodetic_to_enu(ll[:, 0], ll[:, 1], np.zeros(len(ll)), datum)
    return np.column_stack([e, n]), tuple(datum)


def _polyline_len_geo(ll):
    # rough metric length for choosing the longest way (equirectangular, only for ranking)
    if len(ll) < 2:
        return 0.0
    lat = np.radians(ll[:, 0])
    lon = np.radians(ll[:, 1])
    dx = np.diff(lon) * np.cos(0.5 * (lat[1:] + lat[:-1]))
    dy = np.diff(lat)
    return float(np.hypot(dx, dy).sum())


def _read_geojson(path):
    text = _read_text(path)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise TrackError(f"{path}: not valid JSON/GeoJSON: {exc.msg} (line {exc.lineno})") from None
    lines = []

    def walk(obj):
        if isinstance(obj, dict):
            typ = obj.get("type")
            if typ == "FeatureCollection":
                for f in obj.get("features") or []:
                    walk(f)
            elif typ == "Feature":
                walk(obj.get("geometry"))
            elif typ == "GeometryCollection":
                for g in obj.get("geometries") or []:
                    walk(g)
            elif typ == "LineString":
                lines.append(obj.get("coordinates") or [])
            elif typ == "MultiLineString":
                lines.extend(obj.get("coordinates") or [])

    walk(doc)
    if not lines:
        raise TrackError(f"{path}: no GeoJSON LineString found")
    parsed = []
    for coords in lines:
        try:
            arr = np.array([[float(c[1]), float(c[0])] for c in coords], dtype=float)
        except (TypeError, ValueError, IndexError):
            raise TrackError(f"{path}: bad LineString coordinates") from None
        parsed.append(arr.reshape(-1, 2))
    best = max(parsed, key=_polyline_len_geo)
    if len(best) == 0:
        raise TrackError(f"{path}: LineString has no points")
    return best


def _parse_xml(path):
    import xml.etree.ElementTree as ET

    text = _read_text(path)
    try:
        return ET.fromstring(text)
    except ET.ParseError as exc:
        raise TrackError(f"{path}: not valid XML: {exc}") from None


def _local(tag):
    return tag.rsplit("}", 1)[-1]


def _latlon(el, path):
    try:
        return float(el.attrib["lat"]), float(el.attrib["lon"])
    except (KeyError, ValueError):
        raise TrackError(f"{path}: point without numeric lat/lon") from None


def _read_gpx(path):
    root = _parse_xml(path)
    if _local(root.tag) != "gpx":
        raise TrackError(f"{path}: not a GPX file (root element <{_local(root.tag)}>)")
    pts = [_latlon(el, path) for el in root.iter() if _local(el.tag) == "trkpt"]
    if not pts:
        pts = [_latlon(el, path) for el in root.iter() if _local(el.tag) == "rtept"]
    if not pts:
        raise TrackError(f"{path}: GPX has no track or route points")
    return np.array(pts)


def _read_osm(path, way=None):
    root = _parse_xml(path)
    if _local(root.tag) != "osm":
        raise TrackError(f"{path}: not an OpenStreetMap XML file (root <{_local(root.tag)}>)")
    nodes = {}
    for el in root.iter("node"):
        if "id" in el.attrib and "lat" in el.attrib:
            nodes[el.attrib["id"]] = _latlon(el, path)
    ways = {}
    for el in root.iter("way"):
        ways[el.attrib.get("id", "")] = [nd.attrib.get("ref") for nd in el.iter("nd")]
    if not ways:
        raise TrackError(f"{path}: OSM file has no ways")

    def coords(wid):
        refs = ways[wid]
        missing = [r for r in refs if r not in nodes]
        if missing:
            raise TrackError(f"{path}: way {wid} references missing node {missing[0]}")
        return np.array([nodes[r] for r in refs]).reshape(-1, 2)

    if way is not None:
        wid = str(way)
        if wid not in ways:
            raise TrackError(f"{path}: way {wid} not found (file has {len(ways)} ways)")
        return coords(wid)
    best, best_len = None, -1.0
    for wid in ways:
        refs = ways[wid]
        if not refs or any(r not in nodes for r in refs):
            continue
        c = coords(wid)
        ln = _polyline_len_geo(c)
        if ln > best_len:
            best, best_len = c, ln
    if best is None:
        raise TrackError(f"{path}: no way with complete node coordinates")
    return best


def read_geodetic(path, way=None):
    """Raw ``(N, 2)`` lat/lon points of a GeoJSON, GPX or OSM file (no resampling)."""
    ext = _ext(path)
    if ext in (".geojson", ".json"):
        return _read_geojson(path)
    if ext == ".gpx":
        return _read_gpx(path)
    if ext == ".osm":
        return _read_osm(path, way)
    raise TrackError(f"{path}: unknown geodetic track format {ext!r}")


def load_track(name_or_path, way=None, datum=None, ds=0.1) -> Trajectory:
    """Load a built-in track (``gokart``, ``short``) or a track file (by extension).

    Parameters
    ----------
    name_or_path : str or path
    way : int or str, optional
        OSM way id (default: the longest way).
    datum : (lat, lon, alt), optional
        ENU origin for geodetic files (default: their first point at altitude 0).
    ds : float
        Resampling step, m.

    Raises
    ------
    TrackError
        Unknown name, missing file, unknown extension, or bad content.
    """
    key = str(name_or_path)
    if key in BUILTIN_TRACKS and not os.path.exists(key):
        return BUILTIN_TRACKS[key](ds)
    if not os.path.exists(key):
        names = ", ".join(sorted(BUILTIN_TRACKS))
        raise TrackError(f"unknown track {key!r}: not a built-in ({names}) and no such file")
    if os.path.isdir(key):
        raise TrackError(f"{key}: is a directory, not a track file")
    ext = _ext(key)
    base = os.path.splitext(os.path.basename(key))[0]
    if way is not None and ext != ".osm":
        raise TrackError(f"{key}: --way only applies to .osm files")
    if ext == ".csv":
        xy, file_datum = _read_csv(key)
        return _from_points_checked(xy, key, base, file_datum, ds)
    if ext in (".geojson", ".json", ".gpx", ".osm"):
        ll = read_geodetic(key, way)
        xy, used = _geo_to_xy(ll, datum, key)
        return _from_points_checked(xy, key, base, used, ds)
    raise TrackError(f"{key}: unknown track format {ext or '(no extension)'!r} "
                     "(use .csv, .geojson, .json, .gpx or .osm)")


def _from_points_checked(xy, path, name, datum, ds):
    try:
        return Trajectory.from_points(xy, ds=ds, name=name, datum=datum)
    except TrackError as exc:
        raise TrackError(f"{path}: {exc}") from None


def save_csv(traj: Trajectory, path) -> None:
    """Write ``x,y`` (metres, header line). Closed paths repeat the first point at the end
    (so they load back as closed); a geodetic datum is kept as ``# datum: lat lon alt``."""
    xy = np.vstack([traj.xy, traj.xy[:1]]) if traj.closed else traj.xy
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(f"# track: {traj.name or 'unnamed'}, {'closed' if traj.closed else 'open'}, "
                 f"length {traj.length:.3f} m\n")
        if traj.datum is not None:
            fh.write("# datum: {:.9f} {:.9f} {:.3f}\n".format(*traj.datum))
        fh.write("x,y\n")
        for x, y in xy:
            fh.write(f"{x:.6f},{y:.6f}\n")
