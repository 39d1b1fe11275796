"""PSO (Eq. 16) and the vectorised Eq. 15 tuning cost."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal as sig

from bike_balance.pso import constriction, pso_minimize
from bike_balance.tuning import (
    BOUNDS_LOWER,
    BOUNDS_UPPER,
    PENALTY,
    PidCost,
    closed_loop_batch,
    int_t_squared,
    tune_pid,
)
from bike_model.linear import TABLE2_GAINS, PidGains, closed_loop_ss
from bike_model.params import BikeParams
from bike_model.units import kmh_to_ms

T2 = np.array([[TABLE2_GAINS.Kp, TABLE2_GAINS.Ki, TABLE2_GAINS.Kd, TABLE2_GAINS.N]])


def test_constriction_eq16():
    phi = 4.1
    assert constriction() == pytest.approx(2 / abs(2 - phi - math.sqrt(phi**2 - 4 * phi)))
    assert constriction() == pytest.approx(0.7298437881, abs=1e-10)
    assert constriction(kappa=0.5) == pytest.approx(0.5 * constriction())
    with pytest.raises(ValueError):
        constriction(2.0, 2.0)


def _shifted_sphere(X):
    return np.sum((X - np.array([0.3, -1.2, 2.0])) ** 2, axis=1)


def test_finds_known_minimum():
    res = pso_minimize(_shifted_sphere, [-5, -5, -5], [5, 5, 5], swarm_size=30, seed=3,
                       max_iterations=1000, stall_iterations=50, tol=1e-12)
    np.testing.assert_allclose(res.x, [0.3, -1.2, 2.0], atol=1e-5)
    assert res.fun < 1e-9
    assert res.stop_reason == "stall" and res.iterations < 1000
    assert res.evaluations == 30 * (res.iterations + 1)
    assert np.all(np.diff(res.history) <= 0)
    assert res.chi == pytest.approx(constriction())


def test_rosenbrock_minimum():
    def rosen(X):
        return 100 * (X[:, 1] - X[:, 0] ** 2) ** 2 + (1 - X[:, 0]) ** 2

    res = pso_minimize(rosen, [-2, -2], [2, 2], swarm_size=40, seed=1, stall_iterations=100,
                       tol=1e-14)
    np.testing.assert_allclose(res.x, [1.0, 1.0], atol=1e-3)


def test_same_seed_same_result():
    a = pso_minimize(_shifted_sphere, [-5] * 3, [5] * 3, swarm_size=10, seed=42,
                     max_iterations=50)
    b = pso_minimize(_shifted_sphere, [-5] * 3, [5] * 3, swarm_size=10, seed=42,
                     max_iterations=50)
    c = pso_minimize(_shifted_sphere, [-5] * 3, [5] * 3, swarm_size=10, seed=43,
                     max_iterations=50)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.history, b.history)
    assert not np.array_equal(a.x, c.x)


def test_respects_bounds():
    lo, hi = np.array([1.0, -3.0]), np.array([2.0, -2.0])
    seen = []

    def f(X):
        seen.append(X.copy())
        return np.sum(X**2, axis=1)  # unconstrained minimum (0, 0) is outside the box

    res = pso_minimize(f, lo, hi, swarm_size=12, seed=0, max_iterations=200)
    allx = np.concatenate(seen)
    assert np.all(allx >= lo) and np.all(allx <= hi)
    np.testing.assert_allclose(res.x, [1.0, -2.0], atol=1e-9)


def test_stopping_rules():
    flat = pso_minimize(lambda X: np.zeros(len(X)), [0, 0], [1, 1], swarm_size=5, seed=0,
                        stall_iterations=7)
    assert flat.stop_reason == "stall" and flat.iterations == 7
    capped = pso_minimize(_shifted_sphere, [-5] * 3, [5] * 3, swarm_size=5, seed=0,
                          max_iterations=3, stall_iterations=100)
    assert capped.stop_reason == "max_iterations" and capped.iterations == 3
    assert len(capped.history) == 4
    nan = pso_minimize(lambda X: np.where(X[:, 0] > 0.5, np.nan, X[:, 0]), [0], [1],
                       swarm_size=8, seed=0, max_iterations=30)
    assert nan.fun == pytest.approx(0.0, abs=1e-3)


def test_int_t_squared_closed_form():
    """Scalar ``x' = -a x``: ``int t x0^2 e^{-2 a t} dt = x0^2 / (4 a^2)``; 2nd order vs quad."""
    a = np.array([0.5, 2.0, 7.0])
    A = -a[:, None, None] * np.ones((3, 1, 1))
    val = int_t_squared(A, np.array([1.0]), np.array([[1.0], [2.0], [0.5]]))
    np.testing.assert_allclose(val, np.array([1.0, 4.0, 0.25]) / (4 * a**2), rtol=1e-12)
    A2 = np.array([[[0.0, 1.0], [-4.0, -0.8]]])
    t = np.linspace(0, 60, 600001)
    _, y, _ = sig.lsim((A2[0], np.zeros((2, 1)), [[1.0, 0.0]], [[0.0]]), np.zeros_like(t), t,
                       X0=[1.0, 0.0])
    ref = np.trapezoid(t * y**2, t)
    assert int_t_squared(A2, np.array([1.0, 0.0]), np.array([[1.0, 0.0]]))[0] == pytest.approx(
        ref, rel=1e-6)


def test_batched_closed_loop_is_eq19():
    rng = np.random.default_rng(5)
    X = BOUNDS_LOWER + rng.random((6, 4)) * (BOUNDS_UPPER - BOUNDS_LOWER)
    cost = PidCost()
    A, B, Bd, C = closed_loop_batch(cost.plant, X)
    for k in range(len(X)):
        ss = closed_loop_ss(BikeParams(), kmh_to_ms(14), PidGains(*X[k]))
        np.testing.assert_allclose(A[k], ss.A, rtol=1e-13, atol=1e-9)
        np.testing.assert_allclose(B[k], ss.B[:, 0], rtol=1e-13)
        np.testing.assert_allclose(C, ss.C[0])
    np.testing.assert_allclose(Bd, [0, 0, 100, 0, 0, 0])


def test_table2_cost_terms_against_simulation():
    """Exact (Lyapunov) integrals equal quadrature of the simulated step responses."""
    cost = PidCost()
    br = cost.evaluate(T2)
    assert br.stable[0] and br.max_real[0] == pytest.approx(-1.2527, abs=1e-3)
    ss = closed_loop_ss(BikeParams(), kmh_to_ms(14), TABLE2_GAINS)
    t = np.linspace(0, 30, 300001)
    _, y, _ = sig.lsim((ss.A, ss.B, ss.C, ss.D), np.ones_like(t), t)
    itae_l = np.trapezoid(t * (1 - y) ** 2, t)
    _, q, _ = sig.lsim((ss.A, np.array([[0], [0], [100.0], [0], [0], [0]]), ss.C, ss.D),
                       np.ones_like(t), t)
    itae_q = np.trapezoid(t * q**2, t)
    assert br.itae_l[0] == pytest.approx(itae_l, rel=1e-4)
    assert br.itae_q[0] == pytest.approx(itae_q, rel=1e-4)
    expected = (60 - br.crossover[0]) ** 2 + 0.5 * itae_q + 0.5 * itae_l
    assert br.cost[0] == pytest.approx(expected, rel=1e-4)


def test_crossover_against_dense_grid():
    cost = PidCost()
    w = np.linspace(1.0, 500.0, 2_000_001)
    mag = np.abs(PidCost.pid_freq(T2, w[None])[0] * cost.plant_freq(w))
    i = np.nonzero(mag >= 1)[0][-1]
    wc = cost.crossover(T2)[0]
    assert w[i] <= wc <= w[i + 1] + 1e-9
    assert wc == pytest.approx(60.033, abs=1e-3)  # Table II was designed for w_c = 60 rad/s


def test_unstable_gains_get_finite_penalty():
    cost = PidCost()
    X = np.array([[-1.0, -1.0, -1.0, 10.0], [0.0, 0.0, 0.0, 10.0]])  # far too weak: falls
    br = cost.evaluate(X)
    assert not br.stable.any()
    assert np.all(np.isfinite(br.cost)) and np.all(br.cost >= PENALTY)


def test_tune_pid_default_run_beats_table2():
    res = tune_pid(seed=0)
    x = np.array([res.Kp, res.Ki, res.Kd, res.N])
    assert np.all(x >= BOUNDS_LOWER) and np.all(x <= BOUNDS_UPPER)
    assert res.cost <= res.table2_cost
    assert res.crossover_rad_s == pytest.approx(60.0, abs=0.05)
    assert res.table2_cost == pytest.approx(PidCost()(T2)[0])
    assert res.iterations <= 1000
    again = tune_pid(seed=0)
    assert again.summary() == res.summary()
