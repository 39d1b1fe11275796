"""Frames of the bike as ROS tools see them (REP 103 / REP 105), as plain numbers (no rclpy, no
message import): quaternions, the ``odom -> base_link`` pose from a bike state, its covariance
in ``nav_msgs/Odometry`` layout, and joint transforms of the robot description.

Frames (docs/conventions.md): ``map`` is ENU; the estimator fuses GNSS in ``map`` directly, so
``map -> odom`` is the identity (REP 105: the correction an odometry source would drift from)
and ``odom -> base_link`` is the estimated pose. ``base_link`` is at the rear-wheel contact
point and is the heading frame rolled by ``-phi`` (the paper's lean, positive to the left)::

    R_odom_base = Rz(psi) @ Rx(-phi)

Quaternions are ``(x, y, z, w)`` as in ``geometry_msgs/Quaternion`` (scipy's ``Rotation``
order, which does the algebra).

Covariances: ``bike_msgs/BikeState.covariance`` is the row-major 8x8 covariance of
``[x, y, psi, v, phi, phi_dot, delta, delta_dot]``; ``nav_msgs/Odometry`` wants the 6x6 of
``[x, y, z, roll, pitch, yaw]`` (fixed-axis roll, pitch, yaw: ``R = Rz(yaw) Ry(pitch)
Rx(roll)``, so roll = -phi and yaw = psi) and of the twist in ``base_link``
``[vx, vy, vz, wx, wy, wz]``. Both are first-order maps ``J P J^T`` of the state covariance.
``z`` and ``pitch`` are not estimated (flat ground, rear frame level in pitch): they carry
:data:`FLAT_VARIANCE`, small but not zero so a consumer can invert the matrix; every other
variance gets it too, so neither matrix is singular where the map vanishes (at rest the
twist's ``wy`` and ``wz`` do not depend on the state to first order).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

#: Variance given to the quantities the flat-ground model fixes (pose z and pitch; twist vy,
#: vz): the rear contact point does not leave the ground nor slip sideways in the model. Also
#: the floor added to every other variance (a positive-definite matrix: issue 26, a robot_
#: localization or nav2 consumer inverts it).
FLAT_VARIANCE = 1e-9

#: Indices of bike_model's state ``[x, y, psi, v, phi, phi_dot, delta, delta_dot]``.
X, Y, PSI, V, PHI, PHI_DOT, DELTA, DELTA_DOT = range(8)


def _tuple(q) -> tuple[float, ...]:
    return tuple(float(c) for c in q)


def quat_multiply(a: Sequence[float], b: Sequence[float]) -> tuple[float, float, float, float]:
    """Hamilton product ``a * b`` of ``(x, y, z, w)`` quaternions (rotation b, then a)."""
    return _tuple((Rotation.from_quat(a) * Rotation.from_quat(b)).as_quat())


def quat_axis_angle(axis: Sequence[float], angle: float) -> tuple[float, float, float, float]:
    """Rotation by ``angle`` [rad] about ``axis`` (any non-zero length)."""
    u = np.asarray(axis, dtype=float)
    n = float(np.linalg.norm(u))
    if not n > 0.0:
        raise ValueError(f"rotation axis {tuple(axis)!r} has no direction")
    return _tuple(Rotation.from_rotvec(u / n * float(angle)).as_quat())


def quat_rpy(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """URDF ``rpy``: ``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (intrinsic z-y-x)."""
    return _tuple(Rotation.from_euler("ZYX", (yaw, pitch, roll)).as_quat())


def quat_yaw_lean(psi: float, phi: float) -> tuple[float, float, float, float]:
    """Orientation of base_link, ``Rz(psi) @ Rx(-phi)``, in closed form (the 100 Hz path of
    viz_node; the test holds it to :func:`quat_rpy`)."""
    ca, sa = math.cos(0.5 * psi), math.sin(0.5 * psi)
    cb, sb = math.cos(-0.5 * phi), math.sin(-0.5 * phi)
    return (ca * sb, sa * sb, sa * cb, ca * cb)


def quat_matrix(q: Sequence[float]) -> np.ndarray:
    """3x3 rotation matrix of a unit ``(x, y, z, w)`` quaternion."""
    return Rotation.from_quat(q).as_matrix()


def rotate(q: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    """``v`` rotated by ``q``."""
    return _tuple(Rotation.from_quat(q).apply(np.asarray(v, dtype=float)))


def _state_cov(cov: Sequence[float]) -> np.ndarray:
    p = np.asarray(cov, dtype=float)
    if p.size != 64:
        raise ValueError(f"state covariance has {p.size} entries, want 64 (8x8 row-major)")
    return p.reshape(8, 8)


def pose_jacobian() -> np.ndarray:
    """d[x, y, z, roll, pitch, yaw] / d state (6x8): roll = -phi, yaw = psi."""
    j = np.zeros((6, 8))
    j[0, X] = j[1, Y] = j[5, PSI] = 1.0
    j[3, PHI] = -1.0
    return j


def pose_covariance(cov: Sequence[float]) -> list[float]:
    """Odometry ``pose.covariance`` (36, row-major) from a BikeState covariance (64), plus
    :data:`FLAT_VARIANCE` on the diagonal (z and pitch are fixed by the model)."""
    j = pose_jacobian()
    out = j @ _state_cov(cov) @ j.T + FLAT_VARIANCE * np.eye(6)
    return [float(c) for c in out.reshape(-1)]


def body_twist(state: Sequence[float], p: float, b: float) -> tuple[float, ...]:
    """Twist of base_link in base_link axes ``(vx, vy, vz, wx, wy, wz)``.

    The rear contact point moves forward at ``v``; base_link turns at the heading rate
    ``psi_dot = v p tan(delta) / (b cos(phi))`` (Eq. 1-5 of the paper's point-mass kinematics:
    ``p = sin(lambda)``, ``b`` the wheelbase) about map z and leans at ``phi_dot`` about x, so
    in base_link (rolled by ``-phi``) ``w = [-phi_dot, -psi_dot sin(phi), psi_dot cos(phi)]``
    (the gyro of bike_model.sensors).
    """
    v, phi, phi_dot, delta = state[V], state[PHI], state[PHI_DOT], state[DELTA]
    k = v * p * math.tan(delta) / b          # = psi_dot cos(phi)
    return (float(v), 0.0, 0.0, float(-phi_dot), float(-k * math.tan(phi)), float(k))


def twist_jacobian(state: Sequence[float], p: float, b: float) -> np.ndarray:
    """d[vx, vy, vz, wx, wy, wz] / d state (6x8) of :func:`body_twist`."""
    v, phi, delta = state[V], state[PHI], state[DELTA]
    t, sec2 = math.tan(delta), 1.0 / math.cos(delta) ** 2
    tp, secp2 = math.tan(phi), 1.0 / math.cos(phi) ** 2
    j = np.zeros((6, 8))
    j[0, V] = 1.0
    j[3, PHI_DOT] = -1.0
    # wz = v p tan(delta) / b
    j[5, V] = p * t / b
    j[5, DELTA] = v * p * sec2 / b
    # wy = -v p tan(delta) tan(phi) / b
    j[4, V] = -p * t * tp / b
    j[4, DELTA] = -v * p * sec2 * tp / b
    j[4, PHI] = -v * p * t * secp2 / b
    return j


def twist_covariance(state: Sequence[float], cov: Sequence[float], p: float,
                     b: float) -> list[float]:
    """Odometry ``twist.covariance`` (36, row-major): ``J P J^T`` at ``state``, plus
    :data:`FLAT_VARIANCE` on the diagonal (vy and vz are fixed by the model)."""
    j = twist_jacobian(state, p, b)
    out = j @ _state_cov(cov) @ j.T + FLAT_VARIANCE * np.eye(6)
    return [float(c) for c in out.reshape(-1)]


def joint_transform(origin_xyz: Sequence[float], origin_rpy: Sequence[float],
                    axis: Sequence[float], joint_type: str, position: float = 0.0):
    """Parent -> child transform of a URDF joint at ``position``: ``(translation, quaternion)``.

    ``revolute``/``continuous``: the origin, then a rotation by ``position`` about ``axis``
    (in the joint frame); ``prismatic``: a translation along ``axis``; ``fixed``: the origin.
    """
    q0 = quat_rpy(*origin_rpy)
    xyz = tuple(float(c) for c in origin_xyz)
    if joint_type == "fixed":
        return xyz, q0
    if joint_type in ("revolute", "continuous"):
        return xyz, quat_multiply(q0, quat_axis_angle(axis, position))
    if joint_type == "prismatic":
        n = math.sqrt(sum(c * c for c in axis))
        d = rotate(q0, [c / n * position for c in axis])
        return tuple(a + b for a, b in zip(xyz, d, strict=True)), q0
    raise ValueError(f"joint type {joint_type!r}: want fixed, revolute, continuous or prismatic")
