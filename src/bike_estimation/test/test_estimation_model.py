"""Process and measurement models against bike_model and finite differences."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from bike_estimation.measurements import gnss_model, imu_model
from bike_estimation.model import (
    N_STATE,
    ModelConstants,
    continuous_derivatives,
    motor_noise_block,
    step,
)
from bike_model.params import BikeParams
from bike_model.plant import Plant
from bike_model.sensors import SensorSuite

P = BikeParams()
K = ModelConstants.from_params(P)


def _states(n, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        x = np.zeros(N_STATE)
        x[:8] = [1.0, 2.0, 0.3, 3.9, 0.1, 0.3, 0.05, 0.4]
        x[:8] += rng.normal(0.0, [1, 1, 1, 0.5, 0.1, 0.3, 0.05, 0.5])
        x[8:] = rng.normal(0.0, 0.01, 2)
        yield x


def _fd(fun, x, eps=1e-6):
    cols = []
    for j in range(len(x)):
        dx = np.zeros(len(x))
        dx[j] = eps
        cols.append((fun(x + dx) - fun(x - dx)) / (2 * eps))
    return np.array(cols).T


def test_continuous_model_is_the_plant_model():
    plant = Plant(P)
    for x in _states(20):
        for u, vc in ((0.7, 4.5), (-3.0, 2.0), (30.0, 4.0)):   # 30 rad/s saturates
            np.testing.assert_allclose(continuous_derivatives(K, x, u, vc)[:8],
                                       plant.derivatives(x[:8], u, vc), atol=1e-12)


@pytest.mark.parametrize("cmd", [(0.7, 4.5), (None, None), (0.7, None)])
def test_step_jacobian_matches_finite_differences(cmd):
    u, vc = cmd
    h = 0.01
    for x in _states(10, seed=1):
        _, F = step(K, x, h, u, vc)
        Fn = _fd(lambda xx: step(K, xx, h, u, vc)[0], x)
        # analytic F drops some O(h^2) cross terms of the midpoint scheme
        np.testing.assert_allclose(F, Fn, atol=5e-4 * h * 10)


def test_step_matches_plant_rk4_over_one_sample():
    plant = Plant(P)
    for x in _states(10, seed=2):
        plant.reset(x[:8])
        plant.advance(0.7, 4.5, 0.01)
        xn, _ = step(K, x, 0.01, 0.7, 4.5)
        err = np.abs(plant.state - xn[:8])
        assert err[4] < 5e-5 and err[5] < 5e-3 and err[2] < 1e-4 and err[:2].max() < 1e-5
        assert err[6] < 1e-8 and err[7] < 1e-6


@pytest.mark.parametrize("arm", [(0.0, 0.0, 0.0), (0.3, 0.0, 0.8)])
def test_imu_model_matches_sensor_suite(arm):
    """Signs and frames of the gyro/accel model equal bike_model.sensors (incl. lever arm)."""
    plant = Plant(P)
    suite = SensorSuite(P, np.random.default_rng(0), imu_lever_arm=arm)
    for x in _states(20, seed=3):
        vc = 4.5
        d = plant.derivatives(x[:8], 0.7, vc)
        true = suite.imu_true(x[:8], d[3], d[5])
        z, _ = imu_model(K, x, vc, (arm[0], arm[2]), lean_sign=-1.0)
        z[0] -= x[8]
        z[2] -= x[9]
        np.testing.assert_allclose(z, np.r_[true.gyro, true.accel], atol=1e-12)


def test_imu_reads_gravity_and_lean_sign():
    """Upright at rest: accel = [0, 0, g]; lean left (phi > 0): gyro x reads -phi_dot and the
    body y axis tilts down, so accel y reads -g sin(phi)."""
    x = np.zeros(N_STATE)
    x[4] = 0.2
    x[5] = 0.1
    z, _ = imu_model(K, x, None, (0.0, 0.0), -1.0)
    assert z[0] == pytest.approx(-0.1)
    assert z[4] == pytest.approx(-P.g * math.sin(0.2))
    assert z[5] == pytest.approx(P.g * math.cos(0.2))


@pytest.mark.parametrize("vc", [4.5, None])
@pytest.mark.parametrize("arm", [(0.0, 0.0), (0.3, 0.8)])
def test_imu_jacobian_matches_finite_differences(vc, arm):
    for x in _states(10, seed=4):
        _, H = imu_model(K, x, vc, arm, -1.0)
        Hn = _fd(lambda xx: imu_model(K, xx, vc, arm, -1.0)[0], x)
        np.testing.assert_allclose(H, Hn, atol=1e-6)


def test_gnss_model_matches_suite_antenna_and_jacobian():
    suite = SensorSuite(P, np.random.default_rng(0), gnss_sigma_m=1e-12,
                        gnss_antenna=(0.4, 0.0, 1.1))
    from bike_model.geo import geodetic_to_enu

    for x in _states(10, seed=5):
        fix = suite.gnss(x[:8])
        e, n, _ = geodetic_to_enu(fix.lat, fix.lon, fix.alt, suite.datum)
        z, H = gnss_model(x, (0.4, 1.1), -1.0)
        np.testing.assert_allclose(z, [e, n], atol=1e-6)
        Hn = _fd(lambda xx: gnss_model(xx, (0.4, 1.1), -1.0)[0], x)
        np.testing.assert_allclose(H, Hn, atol=1e-7)


def test_motor_noise_block_is_the_exact_integral():
    psd, h, k = 0.0049, 0.01, K.motor_pole

    def integ(f):
        return quad(f, 0.0, h, epsabs=1e-14)[0] * psd

    Q = motor_noise_block(K, h, psd)
    # impulse response of [delta, delta_dot] to w at lag s: [1 - e^{-ks}, k e^{-ks}]
    qxx = integ(lambda s: (1 - math.exp(-k * s)) ** 2)
    qxd = integ(lambda s: (1 - math.exp(-k * s)) * k * math.exp(-k * s))
    qdd = integ(lambda s: (k * math.exp(-k * s)) ** 2)
    np.testing.assert_allclose(Q, [[qxx, qxd], [qxd, qdd]], rtol=1e-8)


# ------------------------------------------------------------ roll_model: whipple
def _kw():
    from bike_estimation.model import whipple_roll_coefficients

    return ModelConstants.from_params(P, whipple_roll=whipple_roll_coefficients("paper"))


def test_whipple_roll_is_the_linearised_whipple_bicycle_driven_through_the_motor():
    """The estimator's Whipple lean acceleration equals the A, B of
    bike_model.whipple_linear.roll_with_motor_ss (state [delta_dot, phi_dot, phi, delta],
    input the steer-rate command) at small angles, where tan(delta) = delta."""
    from bike_model.whipple_linear import roll_with_motor_ss, set_matrices

    kw = _kw()
    for v in (2.0, 3.9, 5.5):
        ss = roll_with_motor_ss(set_matrices("paper"), v)
        for x in _states(5, seed=7):
            x[3] = v
            x[4], x[5], x[6], x[7] = 1e-4 * x[4], 1e-3 * x[5], 1e-4 * x[6], 1e-2 * x[7]
            u = 0.01
            xd = continuous_derivatives(kw, x, u, None)
            zs = np.array([x[7], x[5], x[4], x[6]])
            want = ss.A @ zs + ss.B[:, 0] * u
            assert xd[5] == pytest.approx(want[1], rel=1e-9, abs=1e-12)
            assert xd[7] == pytest.approx(want[0], rel=1e-12)


@pytest.mark.parametrize("cmd", [(0.7, 4.5), (None, None), (0.7, None)])
def test_whipple_step_jacobian_matches_finite_differences(cmd):
    u, vc = cmd
    h = 0.01
    kw = _kw()
    for x in _states(10, seed=8):
        _, F = step(kw, x, h, u, vc)
        Fn = _fd(lambda xx: step(kw, xx, h, u, vc)[0], x)
        np.testing.assert_allclose(F, Fn, atol=5e-4 * h * 10)


@pytest.mark.parametrize("vc", [4.5, None])
def test_whipple_imu_jacobian_with_the_heading_trail(vc):
    kw = _kw()
    assert kw.yaw_trail == P.c and K.yaw_trail == 0.0
    for x in _states(10, seed=9):
        z, H = imu_model(kw, x, vc, (0.0, 0.0), -1.0)
        Hn = _fd(lambda xx: imu_model(kw, xx, vc, (0.0, 0.0), -1.0)[0], x)
        np.testing.assert_allclose(H, Hn, atol=1e-6)
        # the gyro z reads the heading rate p (v tan(delta) + c delta_dot) / (b cos(phi)) cos(phi)
        r = P.p * (x[3] * math.tan(x[6]) + P.c * x[7]) / P.b
        assert z[2] - x[9] == pytest.approx(r * math.cos(-x[4]) / math.cos(x[4]), rel=1e-12)


def test_whipple_process_noise_shakes_the_frame_with_the_steer():
    """The Sec. V-A disturbance enters the lean through -M12/M11 (Q = J blk J^T)."""
    from bike_estimation.config import EstimatorConfig
    from bike_estimation.ekf import BikeEstimator
    from bike_estimation.model import DELTA, DELTA_DOT, PHI, PHI_DOT

    est = BikeEstimator(P, EstimatorConfig(roll_model="whipple"))
    est._u = 0.1
    q = est._Q(0.01)
    w = est.k.whipple_roll
    c = -w[1] / w[0]
    blk = motor_noise_block(est.k, 0.01, est.config.steer_disturbance_psd)
    assert q[PHI_DOT, DELTA_DOT] == pytest.approx(c * blk[1, 1], rel=1e-12)
    assert q[PHI, DELTA] == pytest.approx(c * blk[0, 0], rel=1e-12)
    assert q[PHI_DOT, PHI_DOT] >= c * c * blk[1, 1]
    assert np.all(np.linalg.eigvalsh(q) > -1e-18)   # still a covariance
    assert np.allclose(q, q.T)
    base = BikeEstimator(P, EstimatorConfig())
    base._u = 0.1
    assert base._Q(0.01)[PHI_DOT, DELTA_DOT] == 0.0   # Eq. 7: no such coupling
