import math

import numpy as np
import pytest
from scipy import signal
from scipy.linalg import expm

from bike_model.linear import (
    TABLE2_GAINS,
    c2d_zoh,
    closed_loop_ss,
    lateral_ss,
    mpc_model_ss,
    open_loop_ss,
    pid_ss,
    roll_ss,
    roll_tf,
    roll_with_motor_ss,
    steer_motor_ss,
)
from bike_model.params import BikeParams
from bike_model.units import kmh_to_ms

P = BikeParams()


def tf_eval(num, den, s):
    return np.polyval(num, s) / np.polyval(den, s)


def ss_eval(sys, s):
    A, B, C, D = sys
    return (C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B) + D)[0, 0]


def test_roll_ss_entries_match_eq9():
    v = 4.0
    A, B, C, D = roll_ss(P, v)
    a, h, g, b, c, p = P.a, P.h, P.g, P.b, P.c, P.p
    assert A[0, 1] == pytest.approx(g / h)
    assert A[0, 2] == pytest.approx(g * c * a * p**2 / (b * h**2) - p * v**2 / (b * h))
    assert B[0, 0] == pytest.approx(-a * p * v / (b * h))
    assert A[1, 0] == 1.0 and B[2, 0] == 1.0 and C[0, 1] == 1.0 and D[0, 0] == 0.0


def test_h_poles_at_zero_and_pm_sqrt_g_over_h():
    num, den = roll_tf(P, kmh_to_ms(14))
    poles = np.sort(np.roots(den).real)
    r = math.sqrt(P.g / P.h)
    np.testing.assert_allclose(poles, [-r, 0.0, r], atol=1e-9)
    assert r == pytest.approx(4.3667, abs=1e-4)


@pytest.mark.parametrize("v", [1.0, kmh_to_ms(14), 8.0])
def test_ss_transfer_function_equals_eq14(v):
    num, den = roll_tf(P, v)
    sys = roll_ss(P, v)
    for s in (0.3 + 1.1j, 2.0, -1.5 + 0.2j, 10j):
        assert ss_eval(sys, s) == pytest.approx(tf_eval(num, den, s), rel=1e-10)
    # also through scipy's realisation
    n2, d2 = signal.ss2tf(*sys)
    np.testing.assert_allclose(n2[0][-2:] / d2[0], num / den[0], rtol=1e-9, atol=1e-12)


def test_motor_and_series_tf():
    v = 3.0
    num, den = roll_tf(P, v)
    sys = roll_with_motor_ss(P, v)
    assert sys.A.shape == (4, 4)
    assert steer_motor_ss().A[0, 0] == -100.0 and steer_motor_ss().B[0, 0] == 100.0
    # B_phi C_delta coupling: the motor output drives the roll input
    np.testing.assert_allclose(sys.A[1:, 0], roll_ss(P, v).B[:, 0])
    for s in (0.5 + 2j, 3.0, 40j):
        G = 100.0 / (s + 100.0)
        assert ss_eval(sys, s) == pytest.approx(G * tf_eval(num, den, s), rel=1e-10)


def test_pid_ss_equals_eq13():
    k = TABLE2_GAINS
    sys = pid_ss(k)
    for s in (1.0 + 1j, 5.0, 300j):
        R = k.Kp + k.Ki / s + k.Kd * k.N / (1 + k.N / s)
        assert ss_eval(sys, s) == pytest.approx(R, rel=1e-10)


def test_open_and_closed_loop_tf():
    k = TABLE2_GAINS
    v = kmh_to_ms(14)
    num, den = roll_tf(P, v)
    L_sys = open_loop_ss(P, v, k)
    C_sys = closed_loop_ss(P, v, k)
    for s in (0.7 + 3j, 12.0, 80j):
        R = k.Kp + k.Ki / s + k.Kd * k.N / (1 + k.N / s)
        L = R * 100.0 / (s + 100.0) * tf_eval(num, den, s)
        assert ss_eval(L_sys, s) == pytest.approx(L, rel=1e-9)
        assert ss_eval(C_sys, s) == pytest.approx(L / (1 + L), rel=1e-9)


@pytest.mark.parametrize("kmh", [6, 8, 10, 12, 14, 16, 18, 20, 22, 25, 30])
def test_closed_loop_stable_6_to_30_kmh(kmh):
    eig = np.linalg.eigvals(closed_loop_ss(P, kmh_to_ms(kmh), TABLE2_GAINS).A)
    assert eig.shape == (6,)
    assert eig.real.max() < -0.5


@pytest.mark.parametrize("kmh, expect", [(10, -1.2010), (14, -1.2527), (20, -1.2801)])
def test_closed_loop_dominant_pole(kmh, expect):
    eig = np.linalg.eigvals(closed_loop_ss(P, kmh_to_ms(kmh), TABLE2_GAINS).A)
    assert eig.real.max() == pytest.approx(expect, abs=2e-3)
    assert -1.3 <= eig.real.max() <= -1.2


def test_closed_loop_unity_dc_gain():
    # integral action: phi follows a constant phi* with zero steady-state error
    A, B, C, D = closed_loop_ss(P, kmh_to_ms(14))
    dc = (C @ np.linalg.solve(-A, B) + D)[0, 0]
    assert dc == pytest.approx(1.0, abs=1e-9)


def test_lateral_ss():
    v = 5.0
    A, B, C, D = lateral_ss(P, v)
    assert A[2, 0] == v and B[0, 0] == pytest.approx(P.p * v / P.b) and B[1, 1] == 1.0
    np.testing.assert_array_equal(C, np.eye(3))


def test_mpc_model_structure():
    v = kmh_to_ms(14)
    A, B, C, D = mpc_model_ss(P, v)
    assert A.shape == (9, 9) and B.shape == (9, 2) and C.shape == (5, 9) and D.shape == (5, 2)
    Ac, Bc, _, _ = closed_loop_ss(P, v)
    np.testing.assert_array_equal(A[3:, 3:], Ac)
    assert A[0, 8] == pytest.approx(P.p * v / P.b)  # B_K1 from delta
    assert A[2, 0] == pytest.approx(v)
    assert B[1, 0] == 1.0 and B[0, 0] == 0.0
    np.testing.assert_array_equal(B[3:, 1], Bc[:, 0])
    # outputs psi, x, y, phi, delta
    x = np.arange(1.0, 10.0)
    np.testing.assert_array_equal(C @ x, [1, 2, 3, 8, 9])


def test_c2d_matches_expm_of_augmented():
    sys = mpc_model_ss(P, kmh_to_ms(14))
    Ts = 0.1
    d = c2d_zoh(sys, Ts)
    n, m = 9, 2
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = sys.A, sys.B
    E = expm(M * Ts)
    np.testing.assert_allclose(d.A, E[:n, :n], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(d.B, E[:n, n:], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(d.C, sys.C)
    # Ad = expm(A Ts) and, for the invertible roll-with-motor-plus-PID loop, the closed form
    # Bd = A^-1 (Ad - I) B
    cl = closed_loop_ss(P, kmh_to_ms(14))
    dc = c2d_zoh(cl, Ts)
    np.testing.assert_allclose(dc.A, expm(cl.A * Ts), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(
        dc.B, np.linalg.solve(cl.A, (dc.A - np.eye(6)) @ cl.B), rtol=1e-8, atol=1e-12)
    # compare with scipy's ZOH
    ref = signal.cont2discrete(tuple(cl), Ts, method="zoh")
    np.testing.assert_allclose(dc.A, ref[0], atol=1e-10)
    np.testing.assert_allclose(dc.B, ref[1], atol=1e-10)


def test_discrete_closed_loop_stable():
    d = c2d_zoh(closed_loop_ss(P, kmh_to_ms(14)), 0.01)
    assert np.abs(np.linalg.eigvals(d.A)).max() < 1.0
