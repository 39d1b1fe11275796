"""When the estimate becomes valid, and from what (no rclpy): the plausibility check that
catches a diverged filter, the start-heading prior (parameter or reference path) and the state
the filter is reset to when it initialises from that prior.

``estimator_node`` calls these with its parameters and its last measurements; the decisions are
described in docs/estimation.md, section "Node".
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from bike_estimation.model import DELTA, PHI, PSI, V, X, Y


def implausible(x: np.ndarray, P: np.ndarray, max_speed: float) -> str | None:
    """Why the state ``x`` (covariance ``P``) cannot be a bike's, or None when it can.

    A diverged filter stays finite for a while: beyond non-finite values, a speed above
    ``max_speed`` or a lean or steer angle beyond 90 deg is implausible."""
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))):
        return "state or covariance not finite"
    if abs(x[V]) > max_speed or abs(x[PHI]) > 0.5 * math.pi or abs(x[DELTA]) > 0.5 * math.pi:
        return (f"implausible state: v {x[V]:.1f} m/s, lean {math.degrees(x[PHI]):.0f} deg, "
                f"steer {math.degrees(x[DELTA]):.0f} deg")
    return None


def path_rows(poses: Iterable[tuple[float, float, float, float, float, float]]
              ) -> np.ndarray | None:
    """Rows ``(x, y, heading)`` from path poses ``(x, y, qx, qy, qz, qw)``: the heading is the
    pose's yaw, or, where the quaternion is unset (norm ~0 or not finite), the direction to the
    next pose. Rows still without a finite value are dropped; None when none is left."""
    rows = []
    for px, py, qx, qy, qz, qw in poses:
        qn = qx * qx + qy * qy + qz * qz + qw * qw
        psi = (math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
               if math.isfinite(qn) and qn > 1e-6 else math.nan)
        rows.append((float(px), float(py), psi))
    if not rows:
        return None
    a = np.array(rows, float)
    for i in range(len(a) - 1):
        if not math.isfinite(a[i, 2]):
            a[i, 2] = math.atan2(a[i + 1, 1] - a[i, 1], a[i + 1, 0] - a[i, 0])
    a = a[np.all(np.isfinite(a), axis=1)]
    return a if len(a) else None


def path_heading_near(rows: np.ndarray, x: float, y: float, radius: float) -> float | None:
    """Heading of the path row nearest to (x, y) if it is within ``radius``, else None."""
    d = np.hypot(rows[:, 0] - x, rows[:, 1] - y)
    i = int(np.argmin(d))
    return float(rows[i, 2]) if d[i] <= radius else None


def heading_prior(initial_heading: float | None, path: np.ndarray | None,
                  fix: tuple[float, float, float] | None, radius: float
                  ) -> tuple[float | None, str]:
    """``(heading, source)``: the ``initial_heading`` parameter first, else the heading of the
    reference path pose near the GNSS ``fix`` ``(t, east, north)``; ``(None, "")`` without."""
    if initial_heading is not None:
        return initial_heading, "parameter"
    if path is not None and fix is not None:
        psi = path_heading_near(path, fix[1], fix[2], radius)
        if psi is not None:
            return psi, "reference_path"
    return None, ""


@dataclass(frozen=True)
class InitSigmas:
    """Standard deviations the filter starts with when it initialises from a heading prior."""

    heading: float           #: of the prior heading [rad]
    wheel: float             #: wheel speed noise [m/s] (the speed's sigma is at least 0.1)
    position: float = 0.5    #: of the position carried from the last fix [m]


def initial_state(x: np.ndarray, P: np.ndarray, t: float, psi: float, wheel_speed: float,
                  fix: tuple[float, float, float] | None, sigmas: InitSigmas
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The state and covariance the filter restarts from at time ``t`` with the heading ``psi``.

    The speed comes from the wheel: before the heading was known, GNSS fixes seen along a
    wrong heading can pull the filter's speed far off (a ride initialised at -10.4 m/s while
    rolling at 3.9 m/s, and diverged). The position is the newest ``fix`` ``(t, east, north)``
    carried along ``psi`` to ``t`` (before the heading was known, the filter moved it along a
    wrong one between fixes). The rows and columns of what is replaced are decorrelated."""
    x0, P0 = np.array(x, float), np.array(P, float)
    x0[PSI] = psi
    x0[V] = wheel_speed
    idx = [PSI, V]
    if fix is not None:
        tf, e, n = fix
        dt = max(0.0, t - tf)
        x0[X] = e + x0[V] * math.cos(psi) * dt
        x0[Y] = n + x0[V] * math.sin(psi) * dt
        idx = [X, Y, PSI, V]
    P0[idx, :] = 0.0
    P0[:, idx] = 0.0
    P0[PSI, PSI] = sigmas.heading ** 2
    P0[V, V] = max(sigmas.wheel, 0.1) ** 2
    if fix is not None:
        P0[X, X] = P0[Y, Y] = sigmas.position ** 2
    return x0, P0
