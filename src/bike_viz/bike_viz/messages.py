"""TF and odometry messages of the bike (message modules only, no rclpy): the numbers come from
:mod:`bike_common.frames`, the joints from :mod:`bike_model.urdf`.

* ``/tf``: ``odom -> base_link`` (the estimate) and the movable joints of the description
  (``base_link -> rear_wheel_link``, ``base_link -> fork_link``) from ``/bike/joint_states``.
* ``/tf_static``: ``map -> odom`` (identity: the estimator fuses GNSS in ``map``; REP 105) and
  the fixed joints (``fork_link -> front_wheel_link``, ``base_link -> rear_frame_link``,
  ``imu_link``, ``gnss_link``).
* ``nav_msgs/Odometry``: pose in ``odom`` (estimate) or ``map`` (truth), twist in ``base_link``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import Odometry

from bike_common import frames, topics
from bike_model.urdf import Joint


def transform(stamp, parent: str, child: str, xyz: Sequence[float],
              q: Sequence[float]) -> TransformStamped:
    t = TransformStamped()
    t.header.stamp = stamp
    t.header.frame_id = parent
    t.child_frame_id = child
    tr, rot = t.transform.translation, t.transform.rotation
    tr.x, tr.y, tr.z = (float(c) for c in xyz)
    rot.x, rot.y, rot.z, rot.w = (float(c) for c in q)
    return t


def base_transform(stamp, state: Sequence[float],
                   parent: str = topics.ODOM_FRAME) -> TransformStamped:
    """``odom -> base_link`` of a state ``[x, y, psi, v, phi, ...]`` (lean in the rotation)."""
    return transform(stamp, parent, topics.BASE_FRAME, (state[frames.X], state[frames.Y], 0.0),
                     frames.quat_yaw_lean(state[frames.PSI], state[frames.PHI]))


def static_transforms(stamp, joints: Iterable[Joint]) -> list[TransformStamped]:
    """``map -> odom`` and every fixed joint."""
    out = [transform(stamp, topics.MAP_FRAME, topics.ODOM_FRAME, (0, 0, 0), (0, 0, 0, 1))]
    for j in joints:
        if j.type == "fixed":
            xyz, q = frames.joint_transform(j.xyz, j.rpy, j.axis, j.type)
            out.append(transform(stamp, j.parent, j.child, xyz, q))
    return out


def joint_transforms(stamp, joints: Iterable[Joint], positions: dict) -> list[TransformStamped]:
    """The movable joints at ``positions`` (name -> rad); a joint without one is left out."""
    out = []
    for j in joints:
        if j.type != "fixed" and j.name in positions:
            xyz, q = frames.joint_transform(j.xyz, j.rpy, j.axis, j.type, positions[j.name])
            out.append(transform(stamp, j.parent, j.child, xyz, q))
    return out


def odometry(stamp, state: Sequence[float], cov: Sequence[float] | None, p: float, b: float,
             frame_id: str = topics.ODOM_FRAME) -> Odometry:
    """Odometry of base_link: pose in ``frame_id``, twist in base_link, covariances mapped by
    :func:`bike_common.frames.pose_covariance` / ``twist_covariance`` (all zero when ``cov`` is
    None: the truth has no uncertainty)."""
    m = Odometry()
    m.header.stamp = stamp
    m.header.frame_id = frame_id
    m.child_frame_id = topics.BASE_FRAME
    pos, rot = m.pose.pose.position, m.pose.pose.orientation
    pos.x, pos.y, pos.z = float(state[frames.X]), float(state[frames.Y]), 0.0
    rot.x, rot.y, rot.z, rot.w = frames.quat_yaw_lean(state[frames.PSI], state[frames.PHI])
    vx, vy, vz, wx, wy, wz = frames.body_twist(state, p, b)
    lin, ang = m.twist.twist.linear, m.twist.twist.angular
    lin.x, lin.y, lin.z, ang.x, ang.y, ang.z = vx, vy, vz, wx, wy, wz
    if cov is not None:
        m.pose.covariance = frames.pose_covariance(cov)
        m.twist.covariance = frames.twist_covariance(state, cov, p, b)
    return m
