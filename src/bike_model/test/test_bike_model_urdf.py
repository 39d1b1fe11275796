"""The URDF read back as XML and checked against Table I (Persson et al.): wheelbase b = 1.080 m,
trail c = 0.087 m, head angle lambda = 72.95 deg, CoG a = 0.473 m, h = 0.515 m, m = 23.72 kg;
the wheel radius is the project's rolling radius (topics.WHEEL_RADIUS_M, 0.35 m; Table I has
none); movable joints named as on /bike/joint_states."""

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from bike_common import topics
from bike_model.params import BikeParams
from bike_model.urdf import bike_urdf

B, C, LAMBDA_DEG, A, H, M = 1.080, 0.087, 72.95, 0.473, 0.515, 23.72
R = 0.35


def _rpy(r, p, y):
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y),
                              math.sin(y))
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def _axis_angle(axis, q):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(q) * kx + (1 - math.cos(q)) * kx @ kx


def _nums(text):
    return [float(v) for v in text.split()]


class Robot:
    def __init__(self, text):
        self.root = ET.fromstring(text)
        self.links = {e.get("name"): e for e in self.root.findall("link")}
        self.joints = {e.get("name"): e for e in self.root.findall("joint")}
        self.parent_joint = {j.find("child").get("link"): j for j in self.joints.values()}

    def pose(self, link, q=None):
        """(R, p) of ``link`` in base_link at joint positions ``q``."""
        q = q or {}
        if link not in self.parent_joint:
            return np.eye(3), np.zeros(3)
        j = self.parent_joint[link]
        rot, pos = self.pose(j.find("parent").get("link"), q)
        o = j.find("origin")
        rj = _rpy(*_nums(o.get("rpy")))
        if j.get("type") in ("revolute", "continuous"):
            rj = rj @ _axis_angle(_nums(j.find("axis").get("xyz")), q.get(j.get("name"), 0.0))
        return rot @ rj, pos + rot @ np.array(_nums(o.get("xyz")))


@pytest.fixture(scope="module")
def robot():
    return Robot(bike_urdf())


def test_one_tree_rooted_at_base_link(robot):
    children = [j.find("child").get("link") for j in robot.joints.values()]
    assert len(children) == len(set(children))
    assert set(robot.links) - set(children) == {topics.BASE_FRAME}
    for j in robot.joints.values():
        assert j.find("parent").get("link") in robot.links


def test_movable_joints_are_the_joint_state_names(robot):
    movable = {n for n, j in robot.joints.items() if j.get("type") != "fixed"}
    assert movable == {topics.JOINT_STEER, topics.JOINT_REAR_WHEEL} == {"steer", "rear_wheel"}
    assert robot.joints["steer"].get("type") == "revolute"
    lim = robot.joints["steer"].find("limit")
    assert float(lim.get("upper")) == pytest.approx(math.pi / 3)   # Table III |delta| bound
    assert float(lim.get("lower")) == pytest.approx(-math.pi / 3)


def test_wheels_wheelbase_and_radius(robot):
    _, rear = robot.pose("rear_wheel_link")
    rot_f, front = robot.pose("front_wheel_link")
    assert rear == pytest.approx([0.0, 0.0, R], abs=1e-9)
    assert front == pytest.approx([B, 0.0, R], abs=1e-9)    # contact points b apart
    assert rot_f == pytest.approx(np.eye(3), abs=1e-9)      # the front wheel upright at zero steer
    for name in ("rear_wheel_link", "front_wheel_link"):
        cyl = robot.links[name].find("visual/geometry/cylinder")
        assert float(cyl.get("radius")) == R == topics.WHEEL_RADIUS_M
        o = robot.links[name].find("visual/origin")
        # the cylinder's own z axis lies along the wheel's axle (y)
        assert _rpy(*_nums(o.get("rpy"))) @ [0, 0, 1] == pytest.approx([0, -1, 0], abs=1e-9)


def test_steer_axis_at_the_head_angle_with_the_trail(robot):
    rot, p = robot.pose("fork_link")
    u = rot @ np.array(_nums(robot.joints["steer"].find("axis").get("xyz")))
    assert u[1] == pytest.approx(0.0, abs=1e-12) and u[0] < 0 < u[2]   # tilted back
    # (the URDF writes 9 decimals)
    assert math.degrees(math.atan2(u[2], -u[0])) == pytest.approx(LAMBDA_DEG, abs=1e-6)
    ground_x = p[0] - p[2] * u[0] / u[2]                                  # where it meets z = 0
    assert ground_x == pytest.approx(B + C, abs=1e-9)                      # trail c ahead


def test_steering_left_turns_the_front_wheel_left_about_the_axis(robot):
    q = 0.3
    rot, centre = robot.pose("front_wheel_link", {"steer": q})
    assert centre[1] > 0.0                       # delta > 0 steers left
    # the wheel's forward axis after a rotation by q about u = (-cos l, 0, sin l) (Rodrigues):
    # (cos q + cos^2 l (1 - cos q), sin l sin q, -cos l sin l (1 - cos q)); to first order
    # its heading is p q with p = sin(lambda), the p of Eq. 7
    lam = math.radians(LAMBDA_DEG)
    fwd = rot @ [1, 0, 0]
    assert fwd == pytest.approx([math.cos(q) + math.cos(lam) ** 2 * (1 - math.cos(q)),
                                 math.sin(lam) * math.sin(q),
                                 -math.cos(lam) * math.sin(lam) * (1 - math.cos(q))], abs=1e-8)
    fwd = robot.pose("front_wheel_link", {"steer": 1e-4})[0] @ [1, 0, 0]
    assert math.atan2(fwd[1], fwd[0]) == pytest.approx(math.sin(lam) * 1e-4, rel=1e-6)


def _mass_and_com(robot, q=None):
    """Total mass and centre of mass in base_link from every link's inertial."""
    total, moment = 0.0, np.zeros(3)
    for name, link in robot.links.items():
        inertial = link.find("inertial")
        if inertial is None:
            continue
        rot, pos = robot.pose(name, q)
        m = float(inertial.find("mass").get("value"))
        total += m
        moment += m * (pos + rot @ np.array(_nums(inertial.find("origin").get("xyz"))))
    return total, moment / total


def test_the_parts_weigh_table_1s_mass_with_its_centre_of_gravity(robot):
    # Table I: m = 23.72 kg at (a, 0, h); the parts' split is the paper set's (2 + 2 + 3 kg)
    total, com = _mass_and_com(robot)
    assert total == pytest.approx(M, abs=1e-8)
    assert com == pytest.approx([A, 0.0, H], abs=1e-8)
    for name in ("rear_frame_link", "rear_wheel_link", "fork_link", "front_wheel_link"):
        assert float(robot.links[name].find("inertial/mass").get("value")) > 0.0, name
    masses = {n: float(robot.links[n].find("inertial/mass").get("value"))
              for n in ("rear_wheel_link", "front_wheel_link", "fork_link")}
    assert masses == {"rear_wheel_link": 2.0, "front_wheel_link": 2.0, "fork_link": 3.0}
    # the front assembly's centre of mass on the steer axis, 0.6 m up (the paper set)
    rot, p = robot.pose("fork_link")
    c = p + rot @ np.array(_nums(robot.links["fork_link"].find("inertial/origin").get("xyz")))
    u = rot @ [0.0, 0.0, 1.0]
    assert np.linalg.norm(np.cross(c - p, u)) == pytest.approx(0.0, abs=1e-8)
    assert c[2] == pytest.approx(0.6, abs=1e-8)


def test_inertias_are_positive_definite_and_the_root_massless(robot):
    # KDL (robot_state_publisher) warns about a root link with an inertia
    assert robot.links[topics.BASE_FRAME].find("inertial") is None
    for name, link in robot.links.items():
        i = link.find("inertial/inertia")
        if i is None:
            continue
        t = np.array([[float(i.get("ixx")), float(i.get("ixy")), float(i.get("ixz"))],
                      [float(i.get("ixy")), float(i.get("iyy")), float(i.get("iyz"))],
                      [float(i.get("ixz")), float(i.get("iyz")), float(i.get("izz"))]])
        assert np.all(np.linalg.eigvalsh(t) > 0.0), name
        # and physical: each principal moment at most the sum of the other two
        ev = np.linalg.eigvalsh(t)
        assert ev[2] <= ev[0] + ev[1] + 1e-12, name


def test_no_link_is_named_as_a_joint(robot):
    # SDFormat (gz sdf -k on the converted file) refuses a link and a joint of one name
    assert not set(robot.links) & set(robot.joints), set(robot.links) & set(robot.joints)


def test_the_imu_frame_sits_at_the_mount_the_plant_and_estimator_use(robot):
    from bike_model.whipple_params import resolve

    s = resolve("paper")   # the rear frame's centre of mass, benchmark axes (z down)
    assert robot.pose(topics.IMU_FRAME)[1] == pytest.approx(
        [s["imu_x"], -s["imu_y"], -s["imu_z"]], abs=1e-9)
    assert s["imu_x"] == s["xB"] and s["imu_z"] == s["zB"]


def test_a_mass_too_small_for_the_parts_is_a_clear_error():
    with pytest.raises(ValueError, match="leaves the rear frame none"):
        bike_urdf(BikeParams(m=6.0))


def test_sensor_frames_and_other_parameters():
    text = bike_urdf(BikeParams(b=1.2), wheel_radius=0.3, imu_xyz=(0.2, 0.0, 0.4),
                     gnss_xyz=(0.1, 0.0, 1.0))
    robot = Robot(text)
    assert robot.pose(topics.IMU_FRAME)[1] == pytest.approx([0.2, 0.0, 0.4])
    assert robot.pose(topics.GNSS_FRAME)[1] == pytest.approx([0.1, 0.0, 1.0])
    assert robot.pose("front_wheel_link")[1] == pytest.approx([1.2, 0.0, 0.3], abs=1e-9)


@pytest.mark.parametrize("kwargs,match", [({"wheel_radius": -0.1}, "wheel_radius"),
                                          ({"wheel_radius": math.nan}, "wheel_radius"),
                                          ({"imu_xyz": (0.0, 1.0)}, "imu_xyz")])
def test_bad_input_is_a_clear_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        bike_urdf(**kwargs)


def test_cli_writes_the_urdf(tmp_path, capsys):
    from bike_model.cli import main

    out = tmp_path / "bike.urdf"
    assert main(["model", "urdf", "-o", str(out)]) == 0
    assert Robot(out.read_text()).pose("front_wheel_link")[1] == pytest.approx([B, 0, R], abs=1e-9)
    assert main(["model", "urdf", "--wheel-radius", "0"]) == 2
    assert "wheel_radius" in capsys.readouterr().err
