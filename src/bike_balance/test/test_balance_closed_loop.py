"""Closed loop: BalancePid at 100 Hz (ZOH) with the nonlinear plant at 1 kHz (bike_model)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bike_balance import BalanceOptions, BalancePid
from bike_balance.closed_loop import run_balance
from bike_model.params import BikeParams
from bike_model.units import kmh_to_ms

SEEDS = range(10)
FIVE_DEG = math.radians(5.0)


def steady_steer(v: float, phi: float, p: BikeParams | None = None) -> float:
    """Steady-state steer for lean ``phi`` from Eq. 9 with ``phi'' = delta' = 0``.

    ``0 = g/h phi + p/(b h) (g c a p / h - v^2) delta`` gives
    ``delta = g b phi / (p (v^2 - g c a p / h))``.
    """
    p = BikeParams() if p is None else p
    return p.g * p.b * phi / (p.p * (v * v - p.g * p.c * p.a * p.p / p.h))


@pytest.mark.parametrize("v_kmh", [10.0, 14.0, 20.0])
def test_upright_60s_from_5deg_under_paper_noise(v_kmh):
    """10 seeds x 60 s of PaperNoise (disturbance 0.701 rad/s, lean noise 10^-1.5 deg)."""
    v = kmh_to_ms(v_kmh)
    limit = BikeParams().steer_limit_rad
    for seed in SEEDS:
        run = run_balance(BalancePid(), v, duration=60.0, phi0=FIVE_DEG, seed=seed)
        assert not run.fallen, (v_kmh, seed, run.fall_time)
        assert run.t[-1] == pytest.approx(59.99)
        late = run.t >= 5.0
        # not just upright: regulated near zero lean, no saturation limit cycle
        assert np.max(np.abs(run.phi[late])) < math.radians(1.0), (v_kmh, seed)
        assert run.saturated_fraction < 0.01, (v_kmh, seed)
        assert np.max(np.abs(run.delta)) < limit


@pytest.mark.parametrize("v_kmh", [10.0, 14.0, 20.0])
def test_recovers_from_5deg_without_noise(v_kmh):
    run = run_balance(BalancePid(), kmh_to_ms(v_kmh), duration=10.0, phi0=FIVE_DEG)
    assert not run.fallen
    assert np.max(np.abs(run.phi[run.t >= 8.0])) < math.radians(0.01)
    assert abs(run.delta[-1]) < 1e-3


@pytest.mark.parametrize("v_kmh", [10.0, 14.0, 20.0])
@pytest.mark.parametrize("seed", [None, 3])
def test_follows_5deg_lean_step(v_kmh, seed):
    """Setpoint 0 -> 5 deg at t = 1 s: settles on 5 deg, steady steer as Eq. 9 predicts."""
    v = kmh_to_ms(v_kmh)
    run = run_balance(BalancePid(), v, duration=10.0, seed=seed,
                      phi_ref=lambda t: FIVE_DEG if t >= 1.0 else 0.0)
    assert not run.fallen
    t, phi = run.t, run.phi
    after = t >= 1.0
    assert np.max(phi[after]) < 1.25 * FIVE_DEG  # overshoot < 25 %
    rise = t[after][np.argmax(phi[after] >= 0.9 * FIVE_DEG)] - 1.0
    assert 0.1 < rise < 1.0
    tol = math.radians(0.05 if seed is None else 0.4)
    assert np.max(np.abs(phi[t >= 5.0] - FIVE_DEG)) < tol
    assert abs(np.mean(phi[t >= 7.0]) - FIVE_DEG) < math.radians(0.05)
    if seed is None:
        # the plant is nonlinear (Eq. 7); the linear Eq. 9 steady state agrees to 1 %
        assert np.mean(run.delta[t >= 7.0]) == pytest.approx(steady_steer(v, FIVE_DEG),
                                                               rel=0.01)
    assert run.saturated_fraction == 0.0


def test_tustin_limit_cycles_at_20kmh():
    """The reason for the default derivative pole: Tustin saturates in a limit cycle."""
    pid = BalancePid(options=BalanceOptions(derivative="tustin"))
    run = run_balance(pid, kmh_to_ms(20.0), duration=20.0, phi0=FIVE_DEG, seed=0)
    assert run.saturated_fraction > 0.05


def test_steer_protection_in_closed_loop():
    """A lean setpoint demanding more steer than the stop allows: delta stays inside.

    The demand is infeasible (the bike falls once the steer is pinned at the protected limit);
    until then the steer angle never passes the protected limit by more than the motor lag.
    """
    v = kmh_to_ms(10.0)
    pid = BalancePid()
    lim = pid.limits.steer_limit - pid.limits.steer_margin
    # 30 deg lean at 10 km/h needs ~ 50 deg of steer by Eq. 9: near the 60 deg stop
    run = run_balance(pid, v, duration=6.0, phi_ref=lambda t: math.radians(30) * (t >= 0.5),
                      stop_on_fall=True)
    assert np.max(np.abs(run.delta)) > lim - 0.01  # the protection was active
    assert np.max(np.abs(run.delta)) <= lim + 0.005
    assert np.all(np.isfinite(run.u))
