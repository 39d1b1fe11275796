"""What the markers show, and the ``visualization_msgs/MarkerArray`` (message modules only, no
rclpy).

Namespaces of ``/bike/markers`` (all in ``map``):

* ``reference_ahead``: the reference path from the point nearest the bike ``ahead_m`` metres
  on (a closed track wraps), LINE_STRIP, green;
* ``prediction``: the MPC's predicted positions (``/bike/mpc/prediction``), LINE_STRIP and
  SPHERE_LIST, orange;
* ``lean_setpoint``: an arrow from the rear contact point along the up direction the lean
  setpoint asks for (``Rz(psi) Rx(-phi*) z``), red; ``lean_limits``: the same for the lean
  bound in force, ``+-phi_max`` of the MPC (Table III: pi/6) in grey, or the supervisor's
  ``lean_setpoint_limit`` in amber while a fresh status has one tighter than that
  (:func:`lean_limit_shown`); ``lean_text``: lean, setpoint and speed;
* ``supervisor_mode``: the supervisor's mode as text above the bike (TEXT_VIEW_FACING), its
  reasons in brackets (``DEGRADED (gnss_lost)``) and on a second line the limits that bind
  (``v <= 10.8 km/h`` when the speed limit is finite, ``lean <= 10.0 deg`` when the lean limit
  is tighter than the MPC's); coloured by mode (:data:`MODE_COLORS`: green TRACKING, yellow
  STARTUP and DEGRADED, orange STOPPING, grey STOPPED, red ESTOP). Without a status for
  ``timeout`` seconds (0.5 s, on the node's monotonic arrival times, never on stamps) it reads
  ``supervisor: no status`` in red (:func:`status_fresh`, :func:`supervisor_markers`);
* ``friction_use``: with the sim plant's Whipple bicycle, one flat disc per wheel at its
  contact point, coloured by that tyre's ``|F_lat| / (mu N)`` as the plant's status
  (``/bike/plant/status``, 10 Hz, the peak since the previous one) reports it
  (:func:`plant_tyres`, :func:`tyre_markers`); ``friction_text`` then reads ``friction use
  rear 0.42 front 0.61 (plant tyres)``. Without those figures (the point mass, the CAN
  bridge, no fresh status): a flat disc on the ground below the centre of mass, coloured by the
  tyres' friction use (:func:`friction_color`: green below 0.7, yellow below 0.9, red from 0.9
  of the limit); ``friction_text``: ``friction use 0.42 (a_lat 2.89 m/s^2, mu 0.70, truth)``.

  That fallback is the point-mass approximation: the friction use is the
  lateral acceleration of the rear contact point ``a_lat = v psi_dot``, ``psi_dot = v p
  tan(delta) / (b cos(phi))`` (:func:`lateral_accel`, the kinematics of
  :func:`bike_common.frames.body_twist`), against the friction limit ``mu g``
  (:func:`friction_use`; ``mu`` 0.7 by default, the paper's Adams model). It is the
  steady-turn part of the demand only: ``bike_sim.batch``'s slide-out check also adds the
  CoG's yaw acceleration and the lean dynamics' terms, which need ``phi_ddot`` (not in
  ``BikeState``), so in curve entries and lean transients the true demand is higher. The state
  is ``/sim/ground_truth`` while it arrives, else the estimate ``/bike/state`` (the text says
  which).
"""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from bike_common import topics
from bike_common.command_gate import (
    DEGRADED,
    ESTOP,
    MODE_NAMES,
    STARTUP,
    STOPPED,
    STOPPING,
    TRACKING,
)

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
                 speed: float | None, lean_limit: float,
                 limit_from_supervisor: bool = False) -> list[Marker]:
    """Setpoint arrow, limit arrows (``+-lean_limit``; amber when ``limit_from_supervisor``,
    grey otherwise) and a text line at the bike's rear contact point."""
    base = Point(x=float(x), y=float(y), z=0.0)
    out = []

    def arrow(ns, mid, angle, color):
        m = _marker(stamp, ns, mid, Marker.ARROW, color, (0.03, 0.06, 0.1))
        ux, uy, uz = lean_up(psi, angle)
        m.points = [base, Point(x=x + ARROW_M * ux, y=y + ARROW_M * uy, z=ARROW_M * uz)]
        return m

    if setpoint is not None:
        out.append(arrow("lean_setpoint", 0, setpoint, _color(0.9, 0.1, 0.1)))
    lim = SUPERVISOR_LIMIT_COLOR if limit_from_supervisor else MPC_LIMIT_COLOR
    out += [arrow("lean_limits", 0, lean_limit, lim), arrow("lean_limits", 1, -lean_limit, lim)]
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
#: the lean_limits arrows: the MPC's bound, or the supervisor's tighter one
MPC_LIMIT_COLOR = _color(0.6, 0.6, 0.6, 0.6)
SUPERVISOR_LIMIT_COLOR = _color(1.0, 0.75, 0.0, 0.8)

# ---------------------------------------------------------------------------- supervisor
GREEN, YELLOW, ORANGE = _color(0.1, 0.8, 0.2), _color(1.0, 0.9, 0.1), _color(1.0, 0.5, 0.0)
GREY, RED = _color(0.6, 0.6, 0.6), _color(0.95, 0.1, 0.1)
#: colour of the ``supervisor_mode`` text per mode number (bike_msgs/SupervisorStatus MODE_*);
#: an unknown mode is red, as is no status
MODE_COLORS = {STARTUP: YELLOW, TRACKING: GREEN, DEGRADED: YELLOW, STOPPING: ORANGE,
               STOPPED: GREY, ESTOP: RED}
NO_STATUS_TEXT = "supervisor: no status"
#: without a status for this long [s] the text says NO_STATUS_TEXT (the consumers of the gate
#: act on their own after 200 ms, bike_common.command_gate; the display is more patient)
SUPERVISOR_TIMEOUT_S = 0.5
#: height of the supervisor text above the rear contact point [m] (over lean_text)
SUPERVISOR_TEXT_Z = ARROW_M + 0.9


def status_fresh(arrival: float | None, now: float, timeout: float = SUPERVISOR_TIMEOUT_S) -> bool:
    """Whether a status that arrived at ``arrival`` (monotonic seconds; None: never) is still
    current at ``now``: younger than ``timeout``."""
    return arrival is not None and now - arrival < timeout


def lean_limit_shown(mpc_limit: float, supervisor_limit: float | None) -> tuple[float, bool]:
    """The lean bound the ``lean_limits`` arrows show, and whether it is the supervisor's:
    ``supervisor_limit`` (from a fresh status; None without one) where it is tighter than the
    MPC's ``mpc_limit``, else ``mpc_limit``."""
    if supervisor_limit is not None and supervisor_limit < mpc_limit:
        return float(supervisor_limit), True
    return float(mpc_limit), False


def supervisor_text(mode: int, mode_name: str, reasons=(), speed_limit: float = math.inf,
                    lean_limit: float | None = None) -> str:
    """``MODE`` or ``MODE (reason, reason)``; a second line with the binding limits:
    ``v <= .. km/h`` for a finite ``speed_limit``, ``lean <= .. deg`` for a ``lean_limit``
    given (the caller passes it only when it is tighter than the MPC's). An empty
    ``mode_name`` falls back to the mode's name (``mode N`` when unknown)."""
    name = mode_name or (MODE_NAMES[mode] if 0 <= mode < len(MODE_NAMES) else f"mode {mode}")
    text = f"{name} ({', '.join(reasons)})" if reasons else name
    limits = []
    if math.isfinite(speed_limit):
        limits.append(f"v <= {speed_limit * 3.6:.1f} km/h")
    if lean_limit is not None:
        limits.append(f"lean <= {math.degrees(lean_limit):.1f} deg")
    return text + ("\n" + ", ".join(limits) if limits else "")


def supervisor_color(mode: int | None) -> ColorRGBA:
    """:data:`MODE_COLORS` of ``mode``; red for None (no status) or an unknown mode."""
    return MODE_COLORS.get(mode, RED) if mode is not None else RED


def supervisor_markers(stamp, x: float, y: float, text: str | None,
                       mode: int | None = None) -> list[Marker]:
    """The ``supervisor_mode`` text above the bike at ``(x, y)``: ``text`` (from
    :func:`supervisor_text`) coloured by ``mode``, or :data:`NO_STATUS_TEXT` in red when
    ``text`` is None (no fresh status)."""
    m = _marker(stamp, "supervisor_mode", 0, Marker.TEXT_VIEW_FACING,
                supervisor_color(mode if text is not None else None), (0, 0, 0.2))
    m.pose.position = Point(x=float(x), y=float(y), z=SUPERVISOR_TEXT_Z)
    m.text = text if text is not None else NO_STATUS_TEXT
    return [m]


def marker_array(markers: list[Marker]) -> MarkerArray:
    return MarkerArray(markers=markers)


# ---------------------------------------------------------------------------- friction
#: tyre-road friction assumed unless the node is told (the paper's Adams model, Sec. V; the
#: Whipple plant's default)
MU_DEFAULT = 0.7
#: friction-use bands: green below FRICTION_WARN, yellow below FRICTION_HIGH, red from it
FRICTION_WARN, FRICTION_HIGH = 0.7, 0.9
#: diameter of the friction_use disc [m]
FRICTION_DISC_M = 0.6
#: the friction use is the truth's while one arrived within this long [s], else the estimate's
TRUTH_TIMEOUT_S = 0.5
#: height of the friction text above the rear contact point [m] (between lean_text and the
#: supervisor's text)
FRICTION_TEXT_Z = ARROW_M + 0.55


def yaw_rate(v: float, phi: float, delta: float, p: float, b: float) -> float:
    """Heading rate of the point-mass kinematics ``psi_dot = v p tan(delta) / (b cos(phi))``
    (``p = sin(lambda)``, ``b`` the wheelbase; :func:`bike_common.frames.body_twist`)."""
    return v * p * math.tan(delta) / (b * math.cos(phi))


def lateral_accel(v: float, phi: float, delta: float, p: float, b: float) -> float:
    """Lateral (centripetal) acceleration of the rear contact point, ``v psi_dot`` [m/s^2],
    positive to the left."""
    return v * yaw_rate(v, phi, delta, p, b)


def friction_use(a_lat: float, mu: float, g: float) -> float:
    """``|a_lat| / (mu g)``: the share of the friction limit the lateral acceleration uses
    (normal force ``m g``, so the mass cancels); inf for a non-finite ``a_lat``."""
    return abs(a_lat) / (mu * g) if math.isfinite(a_lat) else math.inf


def friction_color(use: float) -> ColorRGBA:
    """Green below :data:`FRICTION_WARN`, yellow below :data:`FRICTION_HIGH`, red from it (and
    for NaN)."""
    if use < FRICTION_WARN:
        return GREEN
    if use < FRICTION_HIGH:
        return YELLOW
    return RED


def friction_text(use: float, a_lat: float, mu: float, source: str) -> str:
    """``friction use 0.42 (a_lat 2.89 m/s^2, mu 0.70, truth)``."""
    return f"friction use {use:.2f} (a_lat {abs(a_lat):.2f} m/s^2, mu {mu:.2f}, {source})"


def friction_markers(stamp, x: float, y: float, psi: float, a_cog: float, use: float,
                     text: str) -> list[Marker]:
    """The ``friction_use`` disc on the ground ``a_cog`` ahead of the rear contact point
    ``(x, y)`` along the heading ``psi`` (below the centre of mass, Table I a = 0.473 m),
    coloured by ``use``, and the ``friction_text`` line above the bike."""
    c = friction_color(use)
    disc = _marker(stamp, "friction_use", 0, Marker.CYLINDER, _color(c.r, c.g, c.b, 0.6),
                   (FRICTION_DISC_M, FRICTION_DISC_M, 0.01))
    disc.pose.position = Point(x=float(x + a_cog * math.cos(psi)),
                               y=float(y + a_cog * math.sin(psi)), z=0.005)
    label = _marker(stamp, "friction_text", 0, Marker.TEXT_VIEW_FACING, c, (0, 0, 0.15))
    label.pose.position = Point(x=float(x), y=float(y), z=FRICTION_TEXT_Z)
    label.text = text
    return [disc, label]


def tyre_text(uses: dict) -> str:
    """``friction use rear 0.42 front 0.61 (plant tyres)``."""
    return (f"friction use rear {uses['rear']:.2f} front {uses['front']:.2f} "
            "(plant tyres)")


def tyre_markers(stamp, x: float, y: float, psi: float, wheelbase: float, uses: dict,
                 text: str) -> list[Marker]:
    """Per wheel, a ``friction_use`` disc on the ground at its contact point, coloured by its
    ``|F_lat| / (mu N)`` from the plant's status (id 0 the rear at ``(x, y)``, id 1 the front
    ``wheelbase`` ahead along ``psi``: the steer's and the trail's offsets are left out, a few
    centimetres), and the ``friction_text`` line above the bike."""
    out = []
    for mid, (wheel, ahead) in enumerate((("rear", 0.0), ("front", wheelbase))):
        c = friction_color(uses[wheel])
        disc = _marker(stamp, "friction_use", mid, Marker.CYLINDER, _color(c.r, c.g, c.b, 0.6),
                       (FRICTION_DISC_M, FRICTION_DISC_M, 0.01))
        disc.pose.position = Point(x=float(x + ahead * math.cos(psi)),
                                   y=float(y + ahead * math.sin(psi)), z=0.005)
        out.append(disc)
    worst = friction_color(max(uses["rear"], uses["front"]))
    label = _marker(stamp, "friction_text", 0, Marker.TEXT_VIEW_FACING, worst, (0, 0, 0.15))
    label.pose.position = Point(x=float(x), y=float(y), z=FRICTION_TEXT_Z)
    label.text = text
    return out + [label]


def plant_tyres(status, arrived: float | None, now: float, timeout: float) -> dict | None:
    """The per-wheel friction use of a fresh ``bike_msgs/PlantStatus`` (arrived at
    ``arrived``, monotonic) when both are finite, else None (the point mass, the CAN bridge,
    an old status): then the markers show the point-mass approximation."""
    if status is None or not status_fresh(arrived, now, timeout):
        return None
    uses = {"rear": float(getattr(status, "friction_use_rear", math.nan)),
            "front": float(getattr(status, "friction_use_front", math.nan))}
    return uses if all(math.isfinite(v) and v >= 0.0 for v in uses.values()) else None
