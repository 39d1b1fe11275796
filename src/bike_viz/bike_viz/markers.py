"""What the markers show, and the ``visualization_msgs/MarkerArray`` (message modules only, no
rclpy).

Namespaces of ``/bike/markers`` (all in ``map``):

* ``reference_ahead``: the reference path from the point nearest the bike ``ahead_m`` metres
  on (a closed track wraps), LINE_STRIP, green;
* ``prediction``: the MPC's predicted positions (``/bike/mpc/prediction``), LINE_STRIP and
  SPHERE_LIST, orange;
* ``lean_setpoint``: an arrow from the rear contact point along the up direction the lean
  setpoint asks for (``Rz(psi) Rx(-phi*) z``), red; ``lean_limits``: the same for the MPC's
  lean bound ``+-phi_max`` (Table III: pi/6), grey; ``lean_text``: lean, setpoint and speed.
"""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from bike_common import topics

#: Length of the lean arrows [m] (about the bike's CoG height, Table I h = 0.515 m, doubled).
ARROW_M = 1.0


def path_ahead(points: np.ndarray, x: float, y: float, ahead_m: float,
               closed: bool = False) -> np.ndarray:
    """The rows of ``points`` (N x 2, in path order) from the one nearest ``(x, y)`` until the
    path length from there reaches ``ahead_m`` (the first point past it included); a closed
    path continues from its start. Empty input gives an empty result."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(pts) == 0 or not ahead_m > 0.0:
        return pts[:0]
    start = int(np.argmin(np.hypot(pts[:, 0] - x, pts[:, 1] - y)))
    order = np.arange(start, start + len(pts)) % len(pts) if closed else np.arange(start,
                                                                                  len(pts))
    seq = pts[order]
    seg = np.hypot(*np.diff(seq, axis=0).T) if len(seq) > 1 else np.zeros(0)
    dist = np.concatenate([[0.0], np.cumsum(seg)])
    n = int(np.searchsorted(dist, ahead_m, side="left")) + 1
    return seq[:n]


def lean_up(psi: float, phi: float) -> tuple[float, float, float]:
    """Unit up direction of a bike at heading ``psi`` leaning ``phi`` (paper sign, left > 0):
    ``Rz(psi) Rx(-phi) [0, 0, 1] = (-sin psi sin phi, cos psi sin phi, cos phi)``."""
    return (-math.sin(psi) * math.sin(phi), math.cos(psi) * math.sin(phi), math.cos(phi))


def _color(r, g, b, a=1.0) -> ColorRGBA:
    return ColorRGBA(r=float(r), g=float(g), b=float(b), a=float(a))


def _marker(stamp, ns: str, mid: int, kind: int, color: ColorRGBA, scale) -> Marker:
    m = Marker()
    m.header.stamp = stamp
    m.header.frame_id = topics.MAP_FRAME
    m.ns, m.id, m.type, m.action = ns, mid, kind, Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x, m.scale.y, m.scale.z = (float(s) for s in scale)
    m.color = color
    m.lifetime = Duration(sec=1)   # gone a second after its source stops
    return m


def _points(xy, z: float = 0.02) -> list[Point]:
    return [Point(x=float(a), y=float(b), z=z) for a, b in xy]


def line_markers(stamp, ns: str, xy, color: ColorRGBA, dots: bool = False) -> list[Marker]:
    """A LINE_STRIP (and, with ``dots``, a SPHERE_LIST) through ``xy``; a DELETE when empty."""
    if len(xy) < 2:
        m = _marker(stamp, ns, 0, Marker.LINE_STRIP, color, (0.05, 0, 0))
        m.action = Marker.DELETE
        return [m]
    line = _marker(stamp, ns, 0, Marker.LINE_STRIP, color, (0.05, 0, 0))
    line.points = _points(xy)
    out = [line]
    if dots:
        dot = _marker(stamp, ns, 1, Marker.SPHERE_LIST, color, (0.12, 0.12, 0.12))
        dot.points = _points(xy)
        out.append(dot)
    return out


def lean_markers(stamp, x: float, y: float, psi: float, phi: float, setpoint: float | None,
                 speed: float | None, lean_limit: float) -> list[Marker]:
    """Setpoint arrow, limit arrows and a text line at the bike's rear contact point."""
    base = Point(x=float(x), y=float(y), z=0.0)
    out = []

    def arrow(ns, mid, angle, color):
        m = _marker(stamp, ns, mid, Marker.ARROW, color, (0.03, 0.06, 0.1))
        ux, uy, uz = lean_up(psi, angle)
        m.points = [base, Point(x=x + ARROW_M * ux, y=y + ARROW_M * uy, z=ARROW_M * uz)]
        return m

    if setpoint is not None:
        out.append(arrow("lean_setpoint", 0, setpoint, _color(0.9, 0.1, 0.1)))
    grey = _color(0.6, 0.6, 0.6, 0.6)
    out += [arrow("lean_limits", 0, lean_limit, grey), arrow("lean_limits", 1, -lean_limit, grey)]
    text = _marker(stamp, "lean_text", 0, Marker.TEXT_VIEW_FACING, _color(1, 1, 1), (0, 0, 0.15))
    text.pose.position = Point(x=float(x), y=float(y), z=ARROW_M + 0.3)
    parts = [f"lean {math.degrees(phi):+.1f} deg"]
    if setpoint is not None:
        parts.append(f"setpoint {math.degrees(setpoint):+.1f} deg")
    if speed is not None:
        parts.append(f"v {speed * 3.6:.1f} km/h")
    text.text = ", ".join(parts)
    out.append(text)
    return out


REFERENCE_COLOR = _color(0.1, 0.8, 0.2)
PREDICTION_COLOR = _color(1.0, 0.55, 0.0)


def marker_array(markers: list[Marker]) -> MarkerArray:
    return MarkerArray(markers=markers)
