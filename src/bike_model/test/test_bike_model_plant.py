import math

import numpy as np
import pytest
from scipy.signal import cont2discrete

from bike_model.linear import TABLE2_GAINS, lateral_ss, pid_ss, roll_ss
from bike_model.noise import PaperNoise
from bike_model.params import BikeParams
from bike_model.plant import (
    DELTA,
    DELTA_DOT,
    N_STATE,
    PHI,
    PHI_DOT,
    PSI,
    Plant,
    V,
    X,
    Y,
    upright_state,
)
from bike_model.units import kmh_to_ms

P = BikeParams()


class TustinPid:
    """Minimal 100 Hz discrete PID (Table II gains, Eq. 17 discretised with Tustin)."""

    def __init__(self, Ts=0.01):
        self.A, self.B, self.C, self.D, _ = cont2discrete(
            tuple(pid_ss(TABLE2_GAINS)), Ts, method="bilinear")
        self.x = np.zeros(2)

    def __call__(self, e):
        u = float(self.C[0] @ self.x + self.D[0, 0] * e)
        self.x = self.A @ self.x + self.B[:, 0] * e
        return u


V14 = kmh_to_ms(14)


def closed_loop_run(dt, T=10.0, v=V14, seed=3, lean_ref=0.1):
    noise = PaperNoise(seed)
    plant = Plant(P, dt=dt, disturbance=noise.disturbance)
    plant.reset(upright_state(v, phi=0.02))
    pid = TustinPid()
    out = []
    for k in range(int(round(T / 0.01))):
        t = k * 0.01
        ref = lean_ref if 3.0 <= t < 6.0 else 0.0
        meas = plant.state[PHI] + noise.lean_noise()
        plant.advance(pid(ref - meas), v, 0.01)
        out.append(plant.state)
    return np.array(out), plant


def sigma(s):
    return math.tan(s[DELTA]) * P.p / math.cos(s[PHI])


def test_state_layout():
    assert (X, Y, PSI, V, PHI, PHI_DOT, DELTA, DELTA_DOT, N_STATE) == (0, 1, 2, 3, 4, 5, 6, 7, 8)
    s = upright_state(3.0, x=1.0, y=2.0, psi=0.5, phi=0.1)
    np.testing.assert_array_equal(s, [1, 2, 0.5, 3, 0.1, 0, 0, 0])


def test_derivatives_eq5_eq7_eq11_by_hand():
    plant = Plant()
    s = np.array([1.0, 2.0, 0.7, 4.0, 0.15, -0.3, 0.12, 0.4])
    u, vcmd = 0.9, 4.5
    f = plant.derivatives(s, u, vcmd)
    a, h, g, b, c, p = P.a, P.h, P.g, P.b, P.c, P.p
    v, phi, dl = s[V], s[PHI], s[DELTA]
    vd = min((vcmd - v) / P.drive_tau_s, P.max_accel_m_s2)
    assert f[X] == pytest.approx(v * math.cos(0.7))
    assert f[Y] == pytest.approx(v * math.sin(0.7))
    assert f[PSI] == pytest.approx(math.tan(dl) * p / (b * math.cos(phi)) * v)
    assert f[V] == pytest.approx(vd)
    assert f[DELTA] == pytest.approx(s[DELTA_DOT])
    assert f[DELTA_DOT] == pytest.approx(-100 * s[DELTA_DOT] + 100 * u)
    # omega_sigma = d sigma / dt by central differences along the flow
    eps = 1e-6
    ws = (sigma(s + eps * f) - sigma(s - eps * f)) / (2 * eps)
    td = math.tan(dl)
    rhs = (g * (h * math.sin(phi) + c * a * p**2 / b * td)
           - (1 - h * p / b * td * math.tan(phi)) * h * p / b * td * v**2
           - a * h * p / b * td * vd
           - a * h / b * math.cos(phi) * v * ws)
    assert f[PHI_DOT] == pytest.approx(rhs / h**2, rel=1e-7)


@pytest.mark.parametrize("kmh", [10, 14, 20])
def test_linearisation_reproduces_eq9_eq10_eq11_eq20(kmh):
    v = kmh_to_ms(kmh)
    plant = Plant()
    s0 = upright_state(v)
    eps = 1e-6
    J = np.zeros((N_STATE, N_STATE))
    for j in range(N_STATE):
        d = np.zeros(N_STATE)
        d[j] = eps
        fp, fm = plant.derivatives(s0 + d, 0.0, v), plant.derivatives(s0 - d, 0.0, v)
        J[:, j] = (fp - fm) / (2 * eps)
    Ju = (plant.derivatives(s0, eps, v) - plant.derivatives(s0, -eps, v)) / (2 * eps)
    A, B, _, _ = roll_ss(P, v)
    # Eq. 10: state [phi_dot, phi, delta], input delta_dot
    roll_idx = [PHI_DOT, PHI, DELTA]
    np.testing.assert_allclose(J[np.ix_(roll_idx, roll_idx)], A, atol=1e-6)
    np.testing.assert_allclose(J[roll_idx, DELTA_DOT], B[:, 0], atol=1e-6)
    # Eq. 11
    assert J[DELTA_DOT, DELTA_DOT] == pytest.approx(-100.0)
    assert Ju[DELTA_DOT] == pytest.approx(100.0)
    # Eq. 20 (psi, y rows; x' = v)
    Ak, Bk, _, _ = lateral_ss(P, v)
    assert J[PSI, DELTA] == pytest.approx(Bk[0, 0], rel=1e-6)
    assert J[Y, PSI] == pytest.approx(Ak[2, 0], rel=1e-6)
    assert J[X, V] == pytest.approx(1.0)


def test_rk4_matches_numpy_rk4_of_derivatives():
    plant = Plant(dt=2e-3)
    s = np.array([0.0, 0.0, 0.3, 3.0, 0.05, 0.1, 0.02, -0.2])
    plant.reset(s)
    out = plant.step(0.5, 3.5)
    h = 2e-3
    f = plant.derivatives
    k1 = f(s, 0.5, 3.5)
    k2 = f(s + h / 2 * k1, 0.5, 3.5)
    k3 = f(s + h / 2 * k2, 0.5, 3.5)
    k4 = f(s + h * k3, 0.5, 3.5)
    np.testing.assert_allclose(out, s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), rtol=1e-12, atol=1e-14)
    assert plant.t == pytest.approx(2e-3)
    assert plant.distance == pytest.approx(math.hypot(out[X], out[Y]), rel=1e-6)


def test_step_halving_changes_10s_closed_loop_by_less_than_1mm():
    a, pa = closed_loop_run(1e-3)
    b, _ = closed_loop_run(5e-4)
    assert not pa.fallen
    assert np.abs(a[:, PHI]).max() > 0.05  # the lean step really happened
    assert a[-1, X] > 30.0  # rode ~39 m
    err = np.hypot(a[:, X] - b[:, X], a[:, Y] - b[:, Y]).max()
    assert err < 1e-3


def test_closed_loop_lean_tracks_and_turns_left():
    out, plant = closed_loop_run(1e-3, T=6.0, lean_ref=0.1)
    # integral action: lean follows phi* = 0.1 (noise + disturbance: loose tolerance)
    assert out[550:600, PHI].mean() == pytest.approx(0.1, abs=0.01)
    # phi > 0 is a lean to the left: the bike turns counter-clockwise (psi increases)
    assert out[599, PSI] - out[300, PSI] > 0.3


def test_same_seed_same_run():
    a, _ = closed_loop_run(1e-3, T=2.0, seed=11)
    b, _ = closed_loop_run(1e-3, T=2.0, seed=11)
    c, _ = closed_loop_run(1e-3, T=2.0, seed=12)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-6


def test_steady_turn_lean_matches_tan_phi_v2_over_gR():
    # hold phi* and check the steady circle: tan(phi) ~ v^2 / (g R) up to the trail term
    v = 4.0
    plant = Plant(P)
    plant.reset(upright_state(v))
    pid = TustinPid()
    for _ in range(800):
        plant.advance(pid(0.2 - plant.state[PHI]), v, 0.01)
    s = plant.state
    f = plant.derivatives(s, plant.last_input, v)
    R = v / f[PSI]
    assert R > 0
    assert s[PHI] == pytest.approx(0.2, abs=2e-3)
    assert math.tan(s[PHI]) == pytest.approx(v**2 / (P.g * R), rel=0.08)  # trail term ~6%
    # exact steady state of Eq. 7 (phi_dd = 0, v_dot = 0, omega_sigma = 0)
    td = math.tan(s[DELTA])
    g, h, a, b, c, p = P.g, P.h, P.a, P.b, P.c, P.p
    lhs = g * (h * math.sin(s[PHI]) + c * a * p * p / b * td)
    rhs = (1 - h * p / b * td * math.tan(s[PHI])) * h * p / b * td * v * v
    assert lhs == pytest.approx(rhs, rel=1e-3)


def test_steer_limit_saturates_and_zeroes_rate():
    plant = Plant(P)
    plant.reset(upright_state(0.0))
    plant.advance(5.0, 0.0, 0.4)  # 5 rad/s for 0.4 s would give 2 rad > pi/3
    s = plant.state
    assert s[DELTA] == pytest.approx(P.steer_limit_rad)
    assert s[DELTA_DOT] == 0.0
    plant.advance(-5.0, 0.0, 0.05)  # pulling back inward is allowed
    assert plant.state[DELTA] < P.steer_limit_rad - 0.1


def test_steer_rate_input_saturates():
    plant = Plant(P)
    plant.reset(upright_state(0.0))
    plant.advance(1e4, 0.0, 0.1)
    assert plant.last_input == P.steer_rate_limit_rad_s
    assert plant.state[DELTA_DOT] <= P.steer_rate_limit_rad_s + 1e-9


def test_fall_latches_and_freezes():
    plant = Plant(P)
    plant.reset(upright_state(0.0, phi=0.05))
    for _ in range(300):
        plant.advance(0.0, 0.0, 0.01)
        if plant.fallen:
            break
    assert plant.fallen
    frozen = plant.state
    assert abs(frozen[PHI]) > P.fall_angle_rad
    assert abs(frozen[PHI]) < P.fall_angle_rad + 0.05
    t = plant.t
    plant.advance(0.0, 0.0, 0.5)
    np.testing.assert_array_equal(plant.state, frozen)
    assert plant.fallen and plant.t == pytest.approx(t + 0.5)
    plant.reset(upright_state(3.0))
    assert not plant.fallen


def test_drive_model_first_order_with_accel_limit():
    plant = Plant(P)
    plant.reset(upright_state(0.0))
    plant.advance(0.0, 0.5, 0.2)  # small step: linear first order, no limit
    # v(t) = 0.5 (1 - exp(-t/tau)) since |(0.5 - v)/tau| <= 1 < 1.5
    assert plant.state[V] == pytest.approx(0.5 * (1 - math.exp(-0.2 / P.drive_tau_s)), rel=1e-6)
    plant.reset(upright_state(0.0))
    plant.advance(0.0, 5.0, 1.0)  # big step: acceleration-limited ramp
    assert plant.state[V] == pytest.approx(P.max_accel_m_s2 * 1.0, rel=1e-9)
    assert plant.v_dot == pytest.approx(P.max_accel_m_s2)
    plant.advance(0.0, 5.0, 20.0)
    assert plant.state[V] == pytest.approx(5.0, abs=1e-6)


def test_straight_kinematics_and_time():
    plant = Plant(P)
    plant.reset(upright_state(3.0, psi=math.pi / 3))
    s = plant.advance(0.0, 3.0, 2.0)
    assert s[X] == pytest.approx(3.0 * 2.0 * math.cos(math.pi / 3))
    assert s[Y] == pytest.approx(3.0 * 2.0 * math.sin(math.pi / 3))
    assert plant.t == pytest.approx(2.0, abs=1e-12)
    assert plant.distance == pytest.approx(6.0)
    st = plant.state
    st[X] = 99.0  # copy-safe
    assert plant.state[X] != 99.0


def test_reset_validates():
    with pytest.raises(ValueError):
        Plant().reset(np.zeros(3))
    with pytest.raises(ValueError):
        Plant().reset([0, 0, 0, 0, math.nan, 0, 0, 0])


def test_advance_equals_repeated_step():
    a = Plant(P, disturbance=PaperNoise(8).disturbance)
    b = Plant(P, disturbance=PaperNoise(8).disturbance)
    s0 = upright_state(4.0, phi=0.01)
    a.reset(s0)
    b.reset(s0)
    for k in range(20):
        u = 0.3 * math.sin(k)
        a.advance(u, 4.2, 0.01)
        for _ in range(10):
            b.step(u, 4.2)
    np.testing.assert_array_equal(a.state, b.state)
    assert a.t == b.t and a.distance == pytest.approx(b.distance, rel=1e-12)
    assert a.last_input == b.last_input and a.v_dot == b.v_dot
