"""The bike's robot description (URDF) from its parameters: Table I's geometry (no rclpy).

Links and joints (all lengths in metres, in ``base_link`` at zero steer)::

    base_link (rear frame; origin at the rear-wheel contact point, x forward, z up)
      rear_wheel   continuous, axis y, at (0, 0, r)                 <- /bike/joint_states
      steer        revolute about the steer axis, at the head angle <- /bike/joint_states
        fork
          front_wheel  fixed (no front-wheel encoder; a wheel is round, so its spin does
                       not change what a viewer shows)
      imu_link     fixed, at the IMU position
      gnss_link    fixed, at the GNSS antenna

The steer axis is tilted back from the vertical by ``pi/2 - lambda`` (``lambda`` the head
angle) and meets the ground ``c`` (the trail) ahead of the front contact point, which is ``b``
(the wheelbase) ahead of the rear one: its ground point is ``(b + c, 0, 0)``, its upward
direction ``u = (-cos lambda, 0, sin lambda)``. The steer joint sits on the axis where it
passes nearest the front wheel's centre ``(b, 0, r)``; the centre is then ``rake = r cos
lambda - c sin lambda`` ahead of the axis, perpendicular to it (the fork offset). The rear
frame carries the mass ``m`` at the centre of gravity ``(a, 0, h)`` (Table I). The wheel radius
is the project's rolling radius (``bike_common.topics.WHEEL_RADIUS_M``; Table I has none).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

from bike_common import topics

from .params import BikeParams

__all__ = ["Joint", "bike_joints", "bike_urdf", "steer_geometry", "ROBOT_NAME"]

ROBOT_NAME = "riderless_bicycle"
#: Tyre width drawn (visual and collision cylinder length) [m].
TYRE_WIDTH = 0.05


@dataclass(frozen=True)
class Joint:
    name: str
    type: str                      # fixed | revolute | continuous
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    limit: float | None = None     # |position| limit of a revolute joint [rad]


@dataclass(frozen=True)
class SteerGeometry:
    joint_xyz: tuple[float, float, float]   # steer joint origin in base_link
    pitch: float                             # rotation about y of the fork frame (lambda - pi/2)
    rake: float                              # front wheel centre ahead of the axis [m]


def steer_geometry(params: BikeParams, wheel_radius: float) -> SteerGeometry:
    """Where the steer axis is (module docstring)."""
    lam, b, c, r = params.lam, params.b, params.c, float(wheel_radius)
    s = c * math.cos(lam) + r * math.sin(lam)   # along u from the ground point to the joint
    xyz = (b + c - s * math.cos(lam), 0.0, s * math.sin(lam))
    return SteerGeometry(xyz, lam - math.pi / 2, r * math.cos(lam) - c * math.sin(lam))


def bike_joints(params: BikeParams | None = None, wheel_radius: float = topics.WHEEL_RADIUS_M,
                imu_xyz=(0.0, 0.0, 0.0), gnss_xyz=(0.0, 0.0, 0.0)) -> list[Joint]:
    """The joints of the description, parents before children."""
    params = params if params is not None else BikeParams()
    r = float(wheel_radius)
    if not (math.isfinite(r) and r > 0.0):
        raise ValueError(f"wheel_radius: must be a positive length, got {wheel_radius!r}")
    for name, v in (("imu_xyz", imu_xyz), ("gnss_xyz", gnss_xyz)):
        if len(v) != 3 or not all(math.isfinite(float(c)) for c in v):
            raise ValueError(f"{name}: want 3 finite numbers [m], got {list(v)!r}")
    g = steer_geometry(params, r)
    return [
        Joint(topics.JOINT_REAR_WHEEL, "continuous", topics.BASE_FRAME, "rear_wheel",
              (0.0, 0.0, r), axis=(0.0, 1.0, 0.0)),
        Joint(topics.JOINT_STEER, "revolute", topics.BASE_FRAME, "fork", g.joint_xyz,
              (0.0, g.pitch, 0.0), (0.0, 0.0, 1.0), params.steer_limit_rad),
        Joint("front_wheel", "fixed", "fork", "front_wheel", (g.rake, 0.0, 0.0),
              (0.0, -g.pitch, 0.0)),
        Joint("imu", "fixed", topics.BASE_FRAME, topics.IMU_FRAME,
              tuple(float(c) for c in imu_xyz)),
        Joint("gnss", "fixed", topics.BASE_FRAME, topics.GNSS_FRAME,
              tuple(float(c) for c in gnss_xyz)),
    ]


def _f(v) -> str:
    return " ".join(repr(round(float(c), 9)) for c in v)


def _origin(parent: ET.Element, xyz, rpy=(0.0, 0.0, 0.0)) -> None:
    ET.SubElement(parent, "origin", xyz=_f(xyz), rpy=_f(rpy))


def _shape(link: ET.Element, tag: str, geometry: tuple, xyz, rpy, material: str | None) -> None:
    el = ET.SubElement(link, tag)
    _origin(el, xyz, rpy)
    ET.SubElement(ET.SubElement(el, "geometry"), geometry[0], **geometry[1])
    if material is not None:
        ET.SubElement(el, "material", name=material)


def _cylinder_between(link, p0, p1, radius, material) -> None:
    """A cylinder from p0 to p1 in the x-z plane (visual only)."""
    dx, dz = p1[0] - p0[0], p1[2] - p0[2]
    length = math.hypot(dx, dz)
    mid = ((p0[0] + p1[0]) / 2, 0.0, (p0[2] + p1[2]) / 2)
    _shape(link, "visual", ("cylinder", {"radius": repr(radius), "length": repr(round(length, 9))}),
           mid, (0.0, math.atan2(dx, dz), 0.0), material)


def _wheel(link, r) -> None:
    geo = ("cylinder", {"radius": repr(r), "length": repr(TYRE_WIDTH)})
    for tag in ("visual", "collision"):
        _shape(link, tag, geo, (0, 0, 0), (math.pi / 2, 0.0, 0.0),
               "tyre" if tag == "visual" else None)


def bike_urdf(params: BikeParams | None = None, wheel_radius: float = topics.WHEEL_RADIUS_M,
              imu_xyz=(0.0, 0.0, 0.0), gnss_xyz=(0.0, 0.0, 0.0)) -> str:
    """The URDF text (module docstring). ValueError on a bad radius or sensor position."""
    params = params if params is not None else BikeParams()
    joints = bike_joints(params, wheel_radius, imu_xyz, gnss_xyz)
    r = float(wheel_radius)
    g = steer_geometry(params, r)
    robot = ET.Element("robot", name=ROBOT_NAME)
    for name, rgba in (("frame", "0.1 0.35 0.8 1"), ("tyre", "0.1 0.1 0.1 1"),
                       ("fork", "0.7 0.7 0.7 1")):
        ET.SubElement(ET.SubElement(robot, "material", name=name), "color", rgba=rgba)
    links = {j.child for j in joints} | {topics.BASE_FRAME}
    elements = {name: ET.Element("link", name=name) for name in links}
    base = elements[topics.BASE_FRAME]
    inertial = ET.SubElement(base, "inertial")
    _origin(inertial, (params.a, 0.0, params.h))
    ET.SubElement(inertial, "mass", value=repr(params.m))
    # a point mass drawn as a small box of the same mass (URDF needs a positive inertia)
    k = params.m * 0.1 ** 2 / 6.0
    ET.SubElement(inertial, "inertia", ixx=repr(k), iyy=repr(k), izz=repr(k),
                  ixy="0", ixz="0", iyz="0")
    head_top = (g.joint_xyz[0] - 0.25 * math.cos(params.lam), 0.0,
                g.joint_xyz[2] + 0.25 * math.sin(params.lam))
    hub = (0.0, 0.0, r)
    _cylinder_between(base, hub, head_top, 0.015, "frame")      # down tube
    _cylinder_between(base, hub, g.joint_xyz, 0.015, "frame")   # chain stay to the head
    _shape(base, "visual", ("sphere", {"radius": "0.04"}), (params.a, 0.0, params.h), (0, 0, 0),
           "frame")                                             # the centre of gravity
    fork = elements["fork"]
    _cylinder_between(fork, (g.rake, 0.0, 0.0), (0.0, 0.0, 0.3), 0.012, "fork")
    _shape(fork, "visual", ("cylinder", {"radius": "0.02", "length": "0.5"}),
           (0.0, 0.0, 0.25), (0.0, 0.0, 0.0), "fork")          # steerer along the steer axis
    _wheel(elements["rear_wheel"], r)
    _wheel(elements["front_wheel"], r)
    for name in sorted(links):
        robot.append(elements[name])
    for j in joints:
        el = ET.SubElement(robot, "joint", name=j.name, type=j.type)
        ET.SubElement(el, "parent", link=j.parent)
        ET.SubElement(el, "child", link=j.child)
        _origin(el, j.xyz, j.rpy)
        if j.type != "fixed":
            ET.SubElement(el, "axis", xyz=_f(j.axis))
        if j.limit is not None:
            ET.SubElement(el, "limit", lower=repr(-j.limit), upper=repr(j.limit),
                          effort="100", velocity=repr(params.steer_rate_limit_rad_s))
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
