"""bike_common.frames against closed forms: base_link's orientation Rz(psi) Rx(-phi), the
covariance maps into nav_msgs/Odometry's layout, and URDF joint transforms."""

import math

import numpy as np
import pytest

from bike_common import frames


def rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


@pytest.mark.parametrize("psi,phi", [(0.0, 0.0), (0.7, 0.3), (-2.9, -0.5), (math.pi, 0.1)])
def test_yaw_lean_quaternion_is_rz_psi_rx_minus_phi(psi, phi):
    q = frames.quat_yaw_lean(psi, phi)
    assert math.isclose(sum(c * c for c in q), 1.0, rel_tol=1e-12)
    np.testing.assert_allclose(frames.quat_matrix(q), rz(psi) @ rx(-phi), atol=1e-12)
    # the same rotation as URDF/Odometry's fixed-axis rpy with roll = -phi, yaw = psi
    np.testing.assert_allclose(frames.quat_matrix(frames.quat_rpy(-phi, 0.0, psi)),
                               rz(psi) @ rx(-phi), atol=1e-12)


def test_leaning_left_tilts_the_top_of_base_link_to_the_left():
    # the paper's phi > 0 leans left: base_link's z axis gets a +y (north at psi = 0) part
    z_axis = frames.rotate(frames.quat_yaw_lean(0.0, 0.2), (0.0, 0.0, 1.0))
    assert z_axis == pytest.approx((0.0, math.sin(0.2), math.cos(0.2)), abs=1e-12)
    # heading pi/2 (north): forward is +y
    assert frames.rotate(frames.quat_yaw_lean(math.pi / 2, 0.0), (1, 0, 0)) == pytest.approx(
        (0.0, 1.0, 0.0), abs=1e-12)


def test_pose_covariance_maps_x_y_psi_phi_with_the_roll_sign():
    p = np.zeros((8, 8))
    p[frames.X, frames.X], p[frames.Y, frames.Y] = 0.04, 0.09
    p[frames.PSI, frames.PSI], p[frames.PHI, frames.PHI] = 0.01, 0.0025
    p[frames.X, frames.PHI] = p[frames.PHI, frames.X] = 0.003
    p[frames.V, frames.V] = 7.0   # speed is not part of the pose
    c = np.array(frames.pose_covariance(p.reshape(-1))).reshape(6, 6)
    f = frames.FLAT_VARIANCE   # on the diagonal: never singular
    assert (c[0, 0], c[1, 1], c[5, 5], c[3, 3]) == pytest.approx(
        (0.04 + f, 0.09 + f, 0.01 + f, 0.0025 + f), rel=1e-12)
    assert c[0, 3] == c[3, 0] == -0.003          # roll = -phi
    assert c[2, 2] == c[4, 4] == f
    assert 7.0 not in c


def test_twist_in_base_link_is_the_gyro_reading():
    p_, b = math.sin(math.radians(72.95)), 1.080
    v, phi, phi_dot, delta = 4.0, 0.2, -0.3, 0.05
    state = [0, 0, 0, v, phi, phi_dot, delta, 0]
    vx, vy, vz, wx, wy, wz = frames.body_twist(state, p_, b)
    psi_dot = v * p_ * math.tan(delta) / (b * math.cos(phi))
    assert (vx, vy, vz) == (v, 0.0, 0.0)
    assert (wx, wy, wz) == pytest.approx(
        (-phi_dot, -psi_dot * math.sin(phi), psi_dot * math.cos(phi)), rel=1e-12)


def test_twist_covariance_closed_form_and_jacobian():
    p_, b = math.sin(math.radians(72.95)), 1.080
    v = 3.9
    cov = np.zeros((8, 8))
    cov[frames.DELTA, frames.DELTA] = 1e-4
    cov[frames.V, frames.V] = 0.01
    cov[frames.PHI_DOT, frames.PHI_DOT] = 4e-4
    state = [0, 0, 0, v, 0.0, 0.0, 0.0, 0.0]
    c = np.array(frames.twist_covariance(state, cov.reshape(-1), p_, b)).reshape(6, 6)
    # upright, straight: wz = v p tan(delta) / b, so var(wz) = (v p / b)^2 var(delta)
    f = frames.FLAT_VARIANCE
    assert c[5, 5] == pytest.approx((v * p_ / b) ** 2 * 1e-4 + f, rel=1e-12)
    assert c[0, 0] == pytest.approx(0.01 + f) and c[3, 3] == pytest.approx(4e-4 + f)
    # wy = -wz tan(phi) vanishes to first order at phi = 0: only the floor is left
    assert c[4, 4] == f
    # at rest wz does not depend on the state either: still positive definite (issue 26)
    rest = np.array(frames.twist_covariance([0.0] * 8, cov.reshape(-1), p_, b)).reshape(6, 6)
    assert np.all(np.linalg.eigvalsh(rest) > 0.0)
    pose = np.array(frames.pose_covariance(np.zeros(64))).reshape(6, 6)
    assert np.all(np.linalg.eigvalsh(pose) > 0.0)
    # the analytic Jacobian against central differences at a leaned, steered state
    s = np.array([1.0, 2.0, 0.3, 4.2, 0.25, 0.1, 0.08, 0.0])
    j = frames.twist_jacobian(s, p_, b)
    num = np.zeros((6, 8))
    for k in range(8):
        d = np.zeros(8)
        d[k] = 1e-6
        num[:, k] = (np.array(frames.body_twist(s + d, p_, b))
                     - np.array(frames.body_twist(s - d, p_, b))) / 2e-6
    np.testing.assert_allclose(j, num, atol=1e-7)


def test_joint_transforms():
    # a revolute joint pitched back by 17 deg: rotating about its z moves x in a tilted plane
    t, q = frames.joint_transform((1.0, 0.0, 0.5), (0.0, -0.3, 0.0), (0, 0, 1), "revolute",
                                  math.pi / 2)
    assert t == (1.0, 0.0, 0.5)
    np.testing.assert_allclose(frames.quat_matrix(q),
                               frames.quat_matrix(frames.quat_rpy(0, -0.3, 0)) @ rz(math.pi / 2),
                               atol=1e-12)
    t, q = frames.joint_transform((0, 0, 0), (0, 0, 0), (0, 0, 1), "fixed", 5.0)
    assert q == pytest.approx((0, 0, 0, 1))
    t, _ = frames.joint_transform((1, 0, 0), (0, 0, math.pi / 2), (2, 0, 0), "prismatic", 0.5)
    assert t == pytest.approx((1.0, 0.5, 0.0), abs=1e-12)


def test_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match="64"):
        frames.pose_covariance([0.0] * 36)
    with pytest.raises(ValueError, match="no direction"):
        frames.quat_axis_angle((0, 0, 0), 1.0)
    with pytest.raises(ValueError, match="joint type"):
        frames.joint_transform((0, 0, 0), (0, 0, 0), (0, 0, 1), "planar")
