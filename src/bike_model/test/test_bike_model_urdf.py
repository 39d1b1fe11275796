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
    _, rear = robot.pose("rear_wheel")
    rot_f, front = robot.pose("front_wheel")
    assert rear == pytest.approx([0.0, 0.0, R], abs=1e-9)
    assert front == pytest.approx([B, 0.0, R], abs=1e-9)    # contact points b apart
    assert rot_f == pytest.approx(np.eye(3), abs=1e-9)      # the front wheel upright at zero steer
    for name in ("rear_wheel", "front_wheel"):
        cyl = robot.links[name].find("visual/geometry/cylinder")
        assert float(cyl.get("radius")) == R == topics.WHEEL_RADIUS_M
        o = robot.links[name].find("visual/origin")
        # the cylinder's own z axis lies along the wheel's axle (y)
        assert _rpy(*_nums(o.get("rpy"))) @ [0, 0, 1] == pytest.approx([0, -1, 0], abs=1e-9)


def test_steer_axis_at_the_head_angle_with_the_trail(robot):
    rot, p = robot.pose("fork")
    u = rot @ np.array(_nums(robot.joints["steer"].find("axis").get("xyz")))
    assert u[1] == pytest.approx(0.0, abs=1e-12) and u[0] < 0 < u[2]   # tilted back
    # (the URDF writes 9 decimals)
    assert math.degrees(math.atan2(u[2], -u[0])) == pytest.approx(LAMBDA_DEG, abs=1e-6)
    ground_x = p[0] - p[2] * u[0] / u[2]                                  # where it meets z = 0
    assert ground_x == pytest.approx(B + C, abs=1e-9)                      # trail c ahead


def test_steering_left_turns_the_front_wheel_left_about_the_axis(robot):
    q = 0.3
    rot, centre = robot.pose("front_wheel", {"steer": q})
    assert centre[1] > 0.0                       # delta > 0 steers left
    # the wheel's forward axis after a rotation by q about u = (-cos l, 0, sin l) (Rodrigues):
    # (cos q + cos^2 l (1 - cos q), sin l sin q, -cos l sin l (1 - cos q)); to first order
    # its heading is p q with p = sin(lambda), the p of Eq. 7
    lam = math.radians(LAMBDA_DEG)
    fwd = rot @ [1, 0, 0]
    assert fwd == pytest.approx([math.cos(q) + math.cos(lam) ** 2 * (1 - math.cos(q)),
                                 math.sin(lam) * math.sin(q),
                                 -math.cos(lam) * math.sin(lam) * (1 - math.cos(q))], abs=1e-8)
    fwd = robot.pose("front_wheel", {"steer": 1e-4})[0] @ [1, 0, 0]
    assert math.atan2(fwd[1], fwd[0]) == pytest.approx(math.sin(lam) * 1e-4, rel=1e-6)


def test_centre_of_gravity_and_mass(robot):
    inertial = robot.links[topics.BASE_FRAME].find("inertial")
    assert _nums(inertial.find("origin").get("xyz")) == pytest.approx([A, 0.0, H])
    assert float(inertial.find("mass").get("value")) == M


def test_sensor_frames_and_other_parameters():
    text = bike_urdf(BikeParams(b=1.2), wheel_radius=0.3, imu_xyz=(0.2, 0.0, 0.4),
                     gnss_xyz=(0.1, 0.0, 1.0))
    robot = Robot(text)
    assert robot.pose(topics.IMU_FRAME)[1] == pytest.approx([0.2, 0.0, 0.4])
    assert robot.pose(topics.GNSS_FRAME)[1] == pytest.approx([0.1, 0.0, 1.0])
    assert robot.pose("front_wheel")[1] == pytest.approx([1.2, 0.0, 0.3], abs=1e-9)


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
    assert Robot(out.read_text()).pose("front_wheel")[1] == pytest.approx([B, 0, R], abs=1e-9)
    assert main(["model", "urdf", "--wheel-radius", "0"]) == 2
    assert "wheel_radius" in capsys.readouterr().err
