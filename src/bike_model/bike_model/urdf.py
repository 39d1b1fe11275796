"""The bike's robot description (URDF) from its parameters: Table I's geometry (no rclpy).

Joints and the links they carry (all lengths in metres, in ``base_link`` at zero steer)::

    base_link (origin at the rear-wheel contact point, x forward, z up; no inertial: KDL
               and robot_state_publisher want a massless root)
      rear_frame        fixed -> rear_frame_link (the rear frame's mass)
      rear_wheel        continuous, axis y, at (0, 0, r) -> rear_wheel_link
                                                              <- /bike/joint_states
      steer             revolute about the steer axis, at the head angle -> fork_link
                                                              <- /bike/joint_states
        front_wheel     fixed -> front_wheel_link (no front-wheel encoder; a wheel is round,
                        so its spin does not change what a viewer shows)
      imu               fixed -> imu_link, at the IMU's mount
      gnss              fixed -> gnss_link, at the GNSS antenna

No link shares a joint's name (SDFormat refuses that).

The steer axis is tilted back from the vertical by ``pi/2 - lambda`` (``lambda`` the head
angle) and meets the ground ``c`` (the trail) ahead of the front contact point, which is ``b``
(the wheelbase) ahead of the rear one: its ground point is ``(b + c, 0, 0)``, its upward
direction ``u = (-cos lambda, 0, sin lambda)``. The steer joint sits on the axis where it
passes nearest the front wheel's centre ``(b, 0, r)``; the centre is then ``rake = r cos
lambda - c sin lambda`` ahead of the axis, perpendicular to it (the fork offset). The wheel
radius is the project's rolling radius (``bike_common.topics.WHEEL_RADIUS_M``; Table I has
none).

Masses (:func:`mass_split`): Table I gives the whole bike's mass ``m`` and centre of gravity
``(a, 0, h)``; the parts take the ``paper`` Whipple set's assumptions
(:mod:`bike_model.whipple_params`): each wheel 2 kg at its hub, the front assembly 3 kg on the
steer axis 0.6 m above the ground, the rear frame the rest, placed so that the whole bike's
centre of gravity is Table I's; the inertias are that set's. The IMU's mount defaults to that
set's (the rear frame's centre of mass, as the plant and the estimator have it); the GNSS
antenna to ``base_link``'s origin, where the simulated receiver measures.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

from bike_common import topics

from .params import BikeParams

__all__ = ["Joint", "Part", "bike_joints", "bike_urdf", "mass_split", "steer_geometry",
           "ROBOT_NAME", "default_imu_xyz"]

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


@dataclass(frozen=True)
class Part:
    """One link's mass: its centre of mass in ``base_link`` at zero steer and its inertia
    tensor there (kg m^2, ``base_link`` axes: x forward, y left, z up)."""
    link: str
    mass: float
    com: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...]


def _tensor(ixx, iyy, izz, ixz=0.0):
    """The inertia tensor in ``base_link`` axes of one given in the benchmark's (x forward,
    y right, z down): a half turn about x flips the sign of the x-z product."""
    return ((ixx, 0.0, -ixz), (0.0, iyy, 0.0), (-ixz, 0.0, izz))


#: the front assembly's centre of mass above the ground, on the steer axis [m] (the ``paper``
#: set's assumption)
FORK_COM_HEIGHT = 0.6


def mass_split(params: BikeParams | None = None,
               wheel_radius: float = topics.WHEEL_RADIUS_M) -> list[Part]:
    """The bike's mass in parts (module docstring): rear frame, rear wheel, front assembly
    (fork), front wheel. Their masses sum to Table I's ``m`` and their centre of mass is
    Table I's ``(a, 0, h)``:

    ``m_B = m - m_R - m_F - m_H``, ``x_B = (m a - m_F b - m_H x_H) / m_B``,
    ``z_B = (m h - (m_R + m_F) r - m_H z_H) / m_B``.

    ValueError when the parts would leave the rear frame no mass."""
    from .whipple_params import paper_set

    params = params if params is not None else BikeParams()
    r = float(wheel_radius)
    ps = paper_set()
    m_r, m_f, m_h = ps["mR"], ps["mF"], ps["mH"]
    m_b = params.m - m_r - m_f - m_h
    if not m_b > 0.0:
        raise ValueError(f"m: the bike's mass {params.m!r} kg leaves the rear frame none "
                         f"(wheels {m_r + m_f:g} kg, front assembly {m_h:g} kg)")
    z_h = FORK_COM_HEIGHT
    x_h = params.b + params.c - z_h / math.tan(params.lam)   # on the steer axis
    x_b = (params.m * params.a - m_f * params.b - m_h * x_h) / m_b
    z_b = (params.m * params.h - (m_r + m_f) * r - m_h * z_h) / m_b
    return [
        Part("rear_frame_link", m_b, (x_b, 0.0, z_b),
             _tensor(ps["IBxx"] * m_b / ps["mB"], ps["IByy"] * m_b / ps["mB"],
                     ps["IBzz"] * m_b / ps["mB"], ps["IBxz"] * m_b / ps["mB"])),
        Part("rear_wheel_link", m_r, (0.0, 0.0, r), _tensor(ps["IRxx"], ps["IRyy"], ps["IRxx"])),
        Part("fork_link", m_h, (x_h, 0.0, z_h),
             _tensor(ps["IHxx"], ps["IHyy"], ps["IHzz"], ps["IHxz"])),
        Part("front_wheel_link", m_f, (params.b, 0.0, r),
             _tensor(ps["IFxx"], ps["IFyy"], ps["IFxx"])),
    ]


def default_imu_xyz() -> tuple[float, float, float]:
    """The IMU's mount in ``base_link`` (forward, left, up): the ``paper`` set's (the rear
    frame's centre of mass), where the plant and the estimator have it."""
    from .whipple_params import resolve

    s = resolve("paper")
    return (float(s["imu_x"]), -float(s["imu_y"]), -float(s["imu_z"]))


def bike_joints(params: BikeParams | None = None, wheel_radius: float = topics.WHEEL_RADIUS_M,
                imu_xyz=None, gnss_xyz=(0.0, 0.0, 0.0)) -> list[Joint]:
    """The joints of the description, parents before children (``imu_xyz`` None: the
    default mount, :func:`default_imu_xyz`)."""
    params = params if params is not None else BikeParams()
    imu_xyz = default_imu_xyz() if imu_xyz is None else imu_xyz
    r = float(wheel_radius)
    if not (math.isfinite(r) and r > 0.0):
        raise ValueError(f"wheel_radius: must be a positive length, got {wheel_radius!r}")
    for name, v in (("imu_xyz", imu_xyz), ("gnss_xyz", gnss_xyz)):
        if len(v) != 3 or not all(math.isfinite(float(c)) for c in v):
            raise ValueError(f"{name}: want 3 finite numbers [m], got {list(v)!r}")
    g = steer_geometry(params, r)
    return [
        Joint("rear_frame", "fixed", topics.BASE_FRAME, "rear_frame_link", (0.0, 0.0, 0.0)),
        Joint(topics.JOINT_REAR_WHEEL, "continuous", topics.BASE_FRAME, "rear_wheel_link",
              (0.0, 0.0, r), axis=(0.0, 1.0, 0.0)),
        Joint(topics.JOINT_STEER, "revolute", topics.BASE_FRAME, "fork_link", g.joint_xyz,
              (0.0, g.pitch, 0.0), (0.0, 0.0, 1.0), params.steer_limit_rad),
        Joint("front_wheel", "fixed", "fork_link", "front_wheel_link", (g.rake, 0.0, 0.0),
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


def _inertial(link: ET.Element, part: Part, rot_link=None, origin_link=(0.0, 0.0, 0.0)) -> None:
    """``part``'s inertial in ``link``, whose frame is at ``origin_link`` rotated by
    ``rot_link`` (3x3, rows: base axes) in base_link: the centre of mass moved into the link's
    frame, the tensor kept in base_link's axes by the inertial's own rotation."""
    d = [part.com[i] - origin_link[i] for i in range(3)]
    rpy = (0.0, 0.0, 0.0)
    if rot_link is not None:   # a rotation about y by ``pitch``: com in the link, axes back
        pitch = rot_link
        c, s = math.cos(pitch), math.sin(pitch)
        d = [c * d[0] - s * d[2], d[1], s * d[0] + c * d[2]]
        rpy = (0.0, -pitch, 0.0)
    el = ET.SubElement(link, "inertial")
    _origin(el, d, rpy)
    ET.SubElement(el, "mass", value=repr(round(part.mass, 9)))
    t = part.inertia
    ET.SubElement(el, "inertia", ixx=repr(round(t[0][0], 9)), iyy=repr(round(t[1][1], 9)),
                  izz=repr(round(t[2][2], 9)), ixy="0", ixz=repr(round(t[0][2], 9)), iyz="0")


def bike_urdf(params: BikeParams | None = None, wheel_radius: float = topics.WHEEL_RADIUS_M,
              imu_xyz=None, gnss_xyz=(0.0, 0.0, 0.0)) -> str:
    """The URDF text (module docstring). ValueError on a bad radius, sensor position or a
    mass too small for the parts (:func:`mass_split`)."""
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
    parts = {pt.link: pt for pt in mass_split(params, r)}
    _inertial(elements["rear_frame_link"], parts["rear_frame_link"])
    _inertial(elements["rear_wheel_link"], parts["rear_wheel_link"], origin_link=(0.0, 0.0, r))
    _inertial(elements["fork_link"], parts["fork_link"], g.pitch, g.joint_xyz)
    front = (params.b, 0.0, r)   # the front hub, its link's origin (axes as base_link's)
    _inertial(elements["front_wheel_link"], parts["front_wheel_link"], origin_link=front)
    head_top = (g.joint_xyz[0] - 0.25 * math.cos(params.lam), 0.0,
                g.joint_xyz[2] + 0.25 * math.sin(params.lam))
    hub = (0.0, 0.0, r)
    _cylinder_between(base, hub, head_top, 0.015, "frame")      # down tube
    _cylinder_between(base, hub, g.joint_xyz, 0.015, "frame")   # chain stay to the head
    _shape(base, "visual", ("sphere", {"radius": "0.04"}), (params.a, 0.0, params.h), (0, 0, 0),
           "frame")                                             # the centre of gravity
    fork = elements["fork_link"]
    _cylinder_between(fork, (g.rake, 0.0, 0.0), (0.0, 0.0, 0.3), 0.012, "fork")
    _shape(fork, "visual", ("cylinder", {"radius": "0.02", "length": "0.5"}),
           (0.0, 0.0, 0.25), (0.0, 0.0, 0.0), "fork")          # steerer along the steer axis
    _wheel(elements["rear_wheel_link"], r)
    _wheel(elements["front_wheel_link"], r)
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
