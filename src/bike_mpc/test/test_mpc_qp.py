"""The QP of Eq. 23 against closed forms: condensed least squares, bounds, soft constraints."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from bike_model.linear import TABLE2_GAINS, c2d_zoh, mpc_model_ss
from bike_model.params import BikeParams
from bike_mpc.config import MpcConfig
from bike_mpc.qp import MpcQp
from bike_mpc.tracker import ModelCache

V = 14.0 / 3.6
N_INV = 1.0 / TABLE2_GAINS.N
SCALE = np.array([1, 1, 1, N_INV, N_INV, 1, 1, 1, 1.0])
TIGHT = dict(eps_abs=1e-7, eps_rel=1e-7, max_iter=100000, polish=True, time_limit=0.0)
WIDE = dict(soft_outputs=False, v_min_factor=1e-9, v_max_factor=1e9, phi_ref_max=1e9,
            du_min=(-1e9, -1e9), du_max=(1e9, 1e9), y_min=(-1e9,) * 5, y_max=(1e9,) * 5)


@pytest.fixture(scope="module")
def model():
    return ModelCache(BikeParams(), TABLE2_GAINS, 0.1).get(V)


def _scenario(rng, Hp):
    """A plausible random state and reference: bike slightly off a gently curving path."""
    x0 = np.zeros(9)
    x0[3:] = rng.normal(0.0, [1e-4, 1e-4, 0.05, 0.05, 0.03, 0.02])
    s = (np.arange(Hp) + 1) * V * 0.1
    kappa = rng.uniform(-0.08, 0.08)
    r = np.zeros((Hp, 5))
    r[:, 0] = kappa * s
    r[:, 1] = s
    r[:, 2] = 0.5 * kappa * s ** 2 + rng.normal(0.0, 0.2)
    u_prev = np.array([V + rng.normal(0, 0.1), rng.normal(0, 0.05)])
    return x0, r, u_prev


def _condensed_ls(A, B, C, cfg, x0, r, u_prev):
    """Closed-form minimiser of Eq. 23 without bounds, by condensing the dynamics.

    ``x_k = A^k x0 + sum_{i<k} A^(k-1-i) B u_{min(i, M-1)}``, so ``Y = Phi x0 + G U``; the cost
    ``|W_q (Y - r)|^2 + |W_r (U - u_r)|^2 + |W_s (D U - e u_prev)|^2`` is a linear least
    squares problem in ``U`` (stacked square-root weights).
    """
    N, M, nu = cfg.Hp, cfg.Hu, B.shape[1]
    ny = C.shape[0]
    Phi = np.zeros((N * ny, 9))
    G = np.zeros((N * ny, M * nu))
    Ak = np.eye(9)
    for k in range(1, N + 1):
        Ak = A @ Ak
        Phi[(k - 1) * ny:k * ny] = C @ Ak
        for i in range(k):
            j = min(i, M - 1)
            G[(k - 1) * ny:k * ny, j * nu:(j + 1) * nu] += C @ np.linalg.matrix_power(
                A, k - 1 - i) @ B
    wq = np.tile(np.sqrt(cfg.Q), N)
    wr = np.tile(np.sqrt(cfg.R), M)
    ws = np.tile(np.sqrt(cfg.S), M)
    D = np.kron(np.eye(M) - np.eye(M, k=-1), np.eye(nu))
    e = np.zeros(M * nu)
    e[:nu] = u_prev
    lhs = np.vstack([wq[:, None] * G, wr[:, None] * np.eye(M * nu), ws[:, None] * D])
    rhs = np.concatenate([wq * (r.ravel() - Phi @ x0), wr * np.tile(cfg.u_ref, M), ws * e])
    U, *_ = np.linalg.lstsq(lhs, rhs, rcond=None)
    return U.reshape(M, nu)


def test_model_is_zoh_of_eq21_and_cached():
    cache = ModelCache(BikeParams(), TABLE2_GAINS, 0.1)
    A, B, C = cache.get(V)
    sysc = mpc_model_ss(BikeParams(), V, TABLE2_GAINS)
    np.testing.assert_allclose(A, expm(sysc.A * 0.1), rtol=1e-9, atol=1e-9)
    # psi, x, y integrate: x' = v gives B[1, 0] = Ts exactly
    assert B[1, 0] == pytest.approx(0.1)
    assert cache.get(V) is cache.get(V) and len(cache) == 1
    cache.get(20 / 3.6)
    assert len(cache) == 2
    np.testing.assert_allclose(c2d_zoh(sysc, 0.1).B, B)


@pytest.mark.parametrize("Hp,Hu,R", [(10, 4, (0.0, 0.0)), (7, 7, (0.3, 2.0)), (12, 1, (0.1, 0.0))])
def test_unconstrained_qp_equals_condensed_least_squares(model, Hp, Hu, R):
    A, B, C = model
    cfg = MpcConfig(Hp=Hp, Hu=Hu, R=R, **WIDE, **TIGHT)
    qp = MpcQp(A, B, C, cfg, SCALE)
    rng = np.random.default_rng(1234 + Hp)
    for _ in range(3):
        x0, r, u_prev = _scenario(rng, Hp)
        qp.update(x0, r, u_prev)
        sol = qp.solve()
        assert sol.ok, sol.status
        U_ls = _condensed_ls(A, B, C, cfg, x0, r, u_prev)
        np.testing.assert_allclose(sol.U, U_ls, atol=2e-6, rtol=1e-6)
        # the predicted states obey the dynamics, inputs held after Hu
        for k in range(Hp):
            u = sol.U[min(k, Hu - 1)]
            np.testing.assert_allclose(sol.X[k + 1], A @ sol.X[k] + B @ u, atol=1e-6)
        np.testing.assert_allclose(sol.X[0], x0, atol=1e-9)
        # the reported cost is Eq. 23's objective
        J = qp.objective(sol.X, sol.U, sol.slack, r, u_prev)
        assert sol.cost == pytest.approx(J, rel=1e-6, abs=1e-6)


def test_inputs_and_moves_stay_within_bounds(model):
    A, B, C = model
    # extreme scenarios with violated soft bounds need many ADMM iterations (docs/mpc.md)
    cfg = MpcConfig(eps_abs=1e-5, eps_rel=1e-5, max_iter=40000, time_limit=0.0)
    qp = MpcQp(A, B, C, cfg, SCALE)
    rng = np.random.default_rng(7)
    active = {"v": 0, "phi": 0, "dv": 0, "dphi": 0}
    tol = 1e-5
    for _ in range(60):
        x0, r, u_prev = _scenario(rng, cfg.Hp)
        # aggressive references so that the bounds matter: far, sideways, behind, fast turns
        r[:, 2] *= rng.uniform(0, 30)
        r[:, 1] *= rng.uniform(0.2, 2.5)
        u_prev = np.array([rng.uniform(0.0, 8.0), rng.uniform(-1.0, 1.0)])  # even outside
        qp.update(x0, r, u_prev)
        sol = qp.solve()
        assert sol.ok, sol.status
        U = sol.U
        assert np.all(U >= cfg.u_min - tol) and np.all(U <= cfg.u_max + tol)
        du = np.diff(np.vstack([qp.clip_u_prev(u_prev), U]), axis=0)
        assert np.all(du >= np.array(cfg.du_min) - tol)
        assert np.all(du <= np.array(cfg.du_max) + tol)
        active["v"] += np.any(np.isclose(U[:, 0], cfg.u_min[0], atol=1e-4)
                              | np.isclose(U[:, 0], cfg.u_max[0], atol=1e-4))
        active["phi"] += np.any(np.isclose(np.abs(U[:, 1]), cfg.phi_ref_max, atol=1e-4))
        active["dv"] += np.any(np.isclose(np.abs(du[:, 0]), 0.2, atol=1e-4))
        active["dphi"] += np.any(np.isclose(np.abs(du[:, 1]), math.pi / 3, atol=1e-4))
    # the scenarios did exercise every bound
    assert all(n > 0 for n in active.values()), active


def test_soft_bounds_are_exact_when_the_hard_problem_is_feasible(model):
    """Lean bound tightened to 0.05 rad and active: soft == hard, slack 0, duals < w1."""
    A, B, C = model
    bounds = dict(y_min=(-math.pi, -50, -50, -0.05, -math.pi / 3),
                  y_max=(math.pi, 50, 50, 0.05, math.pi / 3))
    hard = MpcQp(A, B, C, MpcConfig(soft_outputs=False, **bounds, **TIGHT), SCALE)
    soft = MpcQp(A, B, C, MpcConfig(soft_outputs=True, **bounds, **TIGHT), SCALE)
    free = MpcQp(A, B, C, MpcConfig(soft_outputs=False, **TIGHT), SCALE)
    rng = np.random.default_rng(3)
    n_active = 0
    for _ in range(5):
        x0, r, u_prev = _scenario(rng, 10)
        x0[3:] = 0.0
        r[:, 2] += 1.5  # a lateral step: needs lean
        for q in (hard, soft, free):
            q.update(x0, r, u_prev)
        sh, ss, sf = hard.solve(), soft.solve(), free.solve()
        assert sh.ok and ss.ok and sf.ok
        n_active += np.abs(sf.X[1:, 7]).max() > 0.05 + 1e-3  # unbounded lean exceeds it
        np.testing.assert_allclose(ss.U, sh.U, atol=1e-5)
        assert ss.slack.max() < 1e-6
        assert sh.dual_max < min(MpcConfig().slack_l1)
        assert np.abs(ss.X[1:, 7]).max() <= 0.05 + 1e-6
    assert n_active == 5


def test_infeasible_hard_output_bound_gives_solution_with_positive_slack(model):
    """Eq. 23 as printed: x <= 0.1 m on the output. Hard: infeasible; soft: solved, slack."""
    A, B, C = model
    x0 = np.zeros(9)
    r = np.zeros((10, 5))
    r[:, 1] = (np.arange(10) + 1) * V * 0.1
    u_prev = np.array([V, 0.0])
    hard = MpcQp(A, B, C, MpcConfig(output_bounds_on="output", soft_outputs=False), SCALE)
    hard.update(x0, r, u_prev)
    sh = hard.solve()
    assert not sh.ok and "infeasible" in sh.status
    soft = MpcQp(A, B, C, MpcConfig(output_bounds_on="output", **TIGHT), SCALE)
    soft.update(x0, r, u_prev)
    ss = soft.solve()
    assert ss.ok
    x_pred = ss.X[1:, 1]
    # the slack is exactly the violation of x <= 0.1 (and zero elsewhere)
    np.testing.assert_allclose(ss.slack[:, 1], np.maximum(x_pred - 0.1, 0.0), atol=1e-6)
    assert ss.slack[:, 1].min() > 0.0
    others = np.delete(ss.slack, 1, axis=1)
    assert np.abs(others).max() < 1e-6
    # the multiplier of a violated bound is the penalty's slope w1 + 2 w2 s
    cfg = MpcConfig()
    assert ss.dual_max == pytest.approx(cfg.slack_l1[1] + 2 * cfg.slack_l2 * ss.slack.max(),
                                        rel=1e-6)
    # ... and it makes the MPC brake as hard as allowed: the consequence documented in mpc.md
    np.testing.assert_allclose(np.diff(np.r_[V, ss.U[:, 0]]), -0.2, atol=1e-5)


def test_tracking_error_bounds_lift_on_held_rows(model):
    """output_bounds_on='error': the bound is on x_k - r_k; held rows lose the upper bound."""
    A, B, C = model
    cfg = MpcConfig(**TIGHT)
    qp = MpcQp(A, B, C, cfg, SCALE)
    r = np.zeros((10, 5))
    r[:, 1] = 0.2  # the reference stops 0.2 m ahead: the bike cannot stop
    held = np.zeros(10, dtype=bool)
    qp.update(np.zeros(9), r, np.array([V, 0.0]))
    s1 = qp.solve()
    assert s1.ok and s1.slack[:, 1].max() > 0.5
    held[1:] = True
    qp.update(np.zeros(9), r, np.array([V, 0.0]), held)
    s2 = qp.solve()
    assert s2.ok
    assert s2.slack[0, 1] > 0 and np.abs(s2.slack[1:, 1]).max() < 1e-6


def test_failure_statuses_are_reported(model):
    A, B, C = model
    qp = MpcQp(A, B, C, MpcConfig(), SCALE)
    x0, r, u_prev = _scenario(np.random.default_rng(0), 10)
    qp.set_max_iter(1)
    qp.update(x0, r, u_prev)
    sol = qp.solve()
    assert not sol.ok and "maximum iterations" in sol.status
    qp.set_max_iter(4000)
    qp.update(x0, r, u_prev)
    assert qp.solve().ok


def test_bad_model_shapes_are_rejected(model):
    A, B, C = model
    with pytest.raises(ValueError):
        MpcQp(A[:8, :8], B, C, MpcConfig())
    with pytest.raises(ValueError):
        MpcQp(A, B, C, MpcConfig(), state_scale=np.zeros(9))


def test_bound_steps_limit_the_output_bounds_to_the_first_k_steps(model):
    """bound_steps=K: bound rows and slacks only for y_1..y_K ("drop"), or L2-only slacks
    beyond K ("l2"); K = Hp (or 0) is the full problem."""
    from bike_mpc.config import MpcConfigError

    A, B, C = model
    r = np.zeros((10, 5))
    r[:, 1] = 0.2  # the reference stops 0.2 m ahead: x-error bound violated from step ~1
    up = np.array([V, 0.0])
    sols = {}
    for key, kw in {"all": {}, "k10": dict(bound_steps=10), "k3": dict(bound_steps=3),
                    "l2": dict(bound_steps=3, bound_tail="l2")}.items():
        qp = MpcQp(A, B, C, MpcConfig(**TIGHT, **kw), SCALE)
        qp.update(np.zeros(9), r, up)
        sols[key] = (qp, qp.solve())
        assert sols[key][1].ok
    np.testing.assert_allclose(sols["k10"][1].U, sols["all"][1].U, atol=1e-6)
    qp3, s3 = sols["k3"]
    assert qp3.layout.nS == 15 and qp3.layout.m == 2 * 8 + 3 * 15
    assert s3.slack.shape == (10, 5) and np.abs(s3.slack[3:]).max() == 0.0
    assert s3.slack[:3, 1].max() > 0.0
    # a relaxation: the far-horizon violations are no longer paid for
    assert s3.cost < sols["all"][1].cost - 1.0
    qpl, sl = sols["l2"]
    assert qpl.layout.nS == 50 and sl.slack[3:, 1].max() > 0.0  # soft beyond K, L2 only
    with pytest.raises(MpcConfigError, match="bound_steps"):
        MpcConfig(bound_steps=11)
