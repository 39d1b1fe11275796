"""Discrete real PID (Eq. 13/17): discretisation against the continuous Eq. 17, protections."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.signal as sig

from bike_balance.pid import (
    DERIVATIVE_METHODS,
    BalanceInputError,
    BalanceLimits,
    BalanceOptions,
    BalancePid,
    Gains,
    derivative_pole,
    table2_gains,
)
from bike_model.linear import TABLE2_GAINS, c2d_zoh, pid_ss, roll_with_motor_ss
from bike_model.params import BikeParams
from bike_model.units import kmh_to_ms

TS = 0.01
G = TABLE2_GAINS
WIDE = BalanceLimits(steer_rate_limit=1e9, steer_limit=3.0, steer_margin=0.0)
PKG = Path(__file__).resolve().parents[1]


def eq17_pid(method="lead", anti_windup="none") -> BalancePid:
    """Controller equal to Eq. 17 on e (b = c = 1), no active limits."""
    return BalancePid(G, WIDE, BalanceOptions(derivative=method, setpoint_weight_p=1.0,
                                              setpoint_weight_d=1.0, anti_windup=anti_windup))


def run_on_error(pid: BalancePid, e: np.ndarray) -> np.ndarray:
    pid.reset(phi_ref=0.0, phi_meas=0.0)  # sample k = -1 is zero
    return np.array([pid.update(float(ek), 0.0, None, TS) for ek in e])


def continuous_eq17(u_in: np.ndarray, t: np.ndarray, interp: bool) -> np.ndarray:
    A, B, C, D = pid_ss(G)
    _, y, _ = sig.lsim((A, B, C, D), u_in, t, interp=interp)
    return y


def test_table2_defaults():
    assert table2_gains() == Gains(G.Kp, G.Ki, G.Kd, G.N)
    assert BalancePid().gains == table2_gains()
    lim = BalanceLimits.from_params(BikeParams())
    assert lim.steer_rate_limit == BikeParams().steer_rate_limit_rad_s
    assert lim.steer_limit == BikeParams().steer_limit_rad
    assert BalanceLimits() == lim


def test_derivative_poles():
    x = G.N * TS
    assert math.isclose(x, 2.344655)
    assert derivative_pole("backward", G.N, TS) == pytest.approx(1 / (1 + x))
    assert derivative_pole("tustin", G.N, TS) == pytest.approx((2 - x) / (2 + x))
    assert derivative_pole("ramp_invariant", G.N, TS) == pytest.approx(math.exp(-x))
    assert derivative_pole("lead", G.N, TS) == -0.5
    # forward Euler would put the pole at 1 - N Ts = -1.34: outside the unit circle, refused
    with pytest.raises(BalanceInputError):
        BalanceOptions(derivative=1 - x)
    with pytest.raises(BalanceInputError):
        BalanceOptions(derivative="forward")


@pytest.mark.parametrize("method", DERIVATIVE_METHODS)
def test_step_response_matches_eq17(method):
    """Unit step of e at t = 0: closed form, and agreement with continuous Eq. 17.

    Discrete closed form: ``u_k = Kp + Ki Ts (k + 1/2) + Kd (1 - a)/Ts a^k``. Continuous
    (Eq. 17, exact at the samples for a step): ``u(t) = Kp + Ki t + Kd N exp(-N t)``.
    Stated tolerance: ``|u_k - u(k Ts)| <= |Ki| Ts / 2 + |Kd N| exp(-N k Ts) + |Kd| (1-a)/Ts
    |a|^k`` at every sample, which is ``|Ki| Ts / 2 + 1e-5`` (0.35 rad/s, 0.4 % of |Kp|) from
    t = 0.3 s on; the offset is the trapezoidal rule's half sample.
    """
    n = 200
    k = np.arange(n)
    t = k * TS
    u = run_on_error(eq17_pid(method), np.ones(n))
    a = derivative_pole(method, G.N, TS)
    K = G.Kd * (1 - a) / TS
    closed = G.Kp + G.Ki * TS * (k + 0.5) + K * a**k
    np.testing.assert_allclose(u, closed, rtol=1e-12, atol=1e-9)
    uc = continuous_eq17(np.ones(n), t, interp=False)
    np.testing.assert_allclose(uc, G.Kp + G.Ki * t + G.Kd * G.N * np.exp(-G.N * t), rtol=1e-9,
                               atol=1e-6)
    bound = abs(G.Ki) * TS / 2 + abs(G.Kd * G.N) * np.exp(-G.N * t) + abs(K) * abs(a) ** k
    assert np.all(np.abs(u - uc) <= bound + 1e-6)
    late = t >= 0.3
    np.testing.assert_allclose(u[late] - uc[late], G.Ki * TS / 2, atol=1e-5)


@pytest.mark.parametrize("method", DERIVATIVE_METHODS)
def test_ramp_response_matches_eq17(method):
    """Unit ramp e = t: ``u_k = Kp t + Ki t^2/2 + Kd (1 - a^k)`` vs ``Kp t + Ki t^2/2 +
    Kd (1 - exp(-N t))``; tolerance ``|Kd| (|a|^k + exp(-N t))`` everywhere, 1e-5 from 0.3 s."""
    n = 300
    k = np.arange(n)
    t = k * TS
    u = run_on_error(eq17_pid(method), t)
    a = derivative_pole(method, G.N, TS)
    closed = G.Kp * t + G.Ki * t**2 / 2 + G.Kd * (1 - a**k)
    np.testing.assert_allclose(u, closed, rtol=1e-10, atol=1e-9)
    uc = continuous_eq17(t, t, interp=True)  # linear interpolation: exact for a ramp
    np.testing.assert_allclose(uc, G.Kp * t + G.Ki * t**2 / 2 + G.Kd * (1 - np.exp(-G.N * t)),
                               rtol=1e-8, atol=1e-6)
    bound = abs(G.Kd) * (np.abs(a) ** k + np.exp(-G.N * t))
    assert np.all(np.abs(u - uc) <= bound + 1e-6)
    np.testing.assert_allclose(u[t >= 0.3], uc[t >= 0.3], atol=1e-5)


def test_measured_lean_path_is_eq17():
    """Default weights (b = 1, c = 0): phi* = 0, phi = -e gives exactly the Eq. 17 response."""
    rng = np.random.default_rng(7)
    e = np.cumsum(rng.normal(size=400)) * 1e-3
    ref = run_on_error(eq17_pid(), e)
    pid = BalancePid(G, WIDE, BalanceOptions(anti_windup="none"))
    pid.reset(phi_ref=0.0, phi_meas=0.0)
    u = np.array([pid.update(0.0, -float(ek), None, TS) for ek in e])
    np.testing.assert_allclose(u, ref, rtol=1e-12, atol=1e-12)


def test_no_derivative_kick_on_setpoint_jump():
    pid = BalancePid(G, WIDE)
    pid.reset()
    for _ in range(10):
        pid.update(0.0, 0.0)
    jump = math.radians(5)
    u = pid.update(jump, 0.0)
    dg = pid.diagnostics
    assert dg.d == 0.0
    assert u == pytest.approx(G.Kp * jump + G.Ki * TS * jump / 2)
    # with the derivative on the error (c = 1) the same jump kicks by Kd (1 - a)/Ts * jump
    kick = BalancePid(G, WIDE, BalanceOptions(setpoint_weight_d=1.0))
    kick.reset()
    for _ in range(10):
        kick.update(0.0, 0.0)
    kick.update(jump, 0.0)
    assert kick.diagnostics.d == pytest.approx(G.Kd * 1.5 / TS * jump)


def test_first_update_primes_memories():
    """Starting at a 5 deg lean gives no derivative kick and only the P + trapezoid terms."""
    pid = BalancePid()
    phi = math.radians(5)
    u = pid.update(0.0, phi, 0.0)
    assert pid.diagnostics.d == 0.0
    assert u == pytest.approx(-G.Kp * phi - G.Ki * TS * phi)


def test_diagnostics_fields_consistent():
    pid = BalancePid()
    pid.update(0.01, 0.02, 0.1)
    dg = pid.state
    assert dg is pid.diagnostics
    assert dg.u_unsat == pytest.approx(dg.p + dg.i + dg.d)
    assert dg.error == pytest.approx(-0.01)
    assert dg.step == 1 and not dg.saturated
    assert set(dg.to_dict()) >= {"p", "i", "d", "u", "u_unsat", "rate_saturated",
                                 "angle_limited", "saturated", "windup_active", "aw_correction"}
    pid.reset()
    assert pid.diagnostics.step == 0 and pid.diagnostics.i == 0.0


def test_rate_saturation():
    pid = BalancePid()
    u = pid.update(0.0, 0.5, 0.0)  # huge lean: |Kp| * 0.5 = 41 rad/s
    assert u == -BalanceLimits().steer_rate_limit or u == BalanceLimits().steer_rate_limit
    assert abs(u) == 20.0 and pid.diagnostics.rate_saturated and pid.diagnostics.saturated


def _hold(pid: BalancePid, phi: float, n: int) -> list[float]:
    return [pid.update(0.0, phi, None, TS) for _ in range(n)]


def test_conditional_integration_stops_windup():
    phi = 0.3  # saturates: |Kp phi| = 24.8 > 20
    none = BalancePid(options=BalanceOptions(anti_windup="none"))
    cond = BalancePid(options=BalanceOptions(anti_windup="conditional"))
    _hold(none, phi, 200)
    _hold(cond, phi, 200)
    # no anti-windup: trapezoid integral of a constant after the primed first sample
    assert none.diagnostics.i == pytest.approx(-G.Ki * phi * TS * 200)
    assert cond.diagnostics.i == 0.0  # saturated from the first sample on: never integrates
    assert cond.diagnostics.windup_active and cond.diagnostics.aw_correction != 0.0
    assert not none.diagnostics.windup_active
    # after the lean returns to zero the wound-up controller stays saturated much longer
    u_none = _hold(none, 0.0, 50)
    u_cond = _hold(cond, 0.0, 50)
    assert abs(u_none[-1]) == 20.0
    assert abs(u_cond[20]) < 1.0  # after the derivative transient of the lean step


def test_back_calculation_fixed_point():
    """Constant saturating error: I converges to ``u_lim - P - Ki Ts e + Ki e Tt``.

    Fixed point of ``I <- I + Ki Ts e + Ts/Tt (u_lim - (P + I + Ki Ts e))`` (D = 0).
    """
    phi = 0.3
    pid = BalancePid(options=BalanceOptions(anti_windup="back_calculation"))
    tt = pid.tracking_time
    assert tt == pytest.approx(math.sqrt(G.Kd / G.Ki))
    _hold(pid, phi, 3000)
    e = -phi
    p = G.Kp * e
    u_lim = 20.0 * np.sign(p)
    assert pid.diagnostics.i == pytest.approx(u_lim - p - G.Ki * TS * e + G.Ki * e * tt,
                                             rel=1e-6)
    assert pid.diagnostics.windup_active


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_steer_angle_protection(sign):
    lim = BalanceLimits()
    dlim = lim.steer_limit - lim.steer_margin
    phi_out = sign * 0.2  # the PID steers into the lean: towards +sign
    # at the limit: outward clamped to zero, angle_limited flagged
    pid = BalancePid()
    u = pid.update(0.0, phi_out, sign * dlim)
    assert u == 0.0 and pid.diagnostics.angle_limited
    # beyond the limit: still zero outward
    pid = BalancePid()
    assert pid.update(0.0, phi_out, sign * (dlim + 0.01)) == 0.0
    # near the limit: exactly what reaches the limit within one sample
    pid = BalancePid()
    u = pid.update(0.0, phi_out, sign * (dlim - 0.05))
    assert u == pytest.approx(sign * 0.05 / TS)
    # inward commands pass unchanged, also beyond the limit
    pid = BalancePid()
    ref = BalancePid().update(0.0, -phi_out, None)
    u = pid.update(0.0, -phi_out, sign * (dlim + 0.01))
    assert u == pytest.approx(ref) and not pid.diagnostics.angle_limited


def test_protection_random_inputs_never_exceed_limits():
    rng = np.random.default_rng(11)
    lim = BalanceLimits()
    dlim = lim.steer_limit - lim.steer_margin
    pid = BalancePid()
    for _ in range(3000):
        delta = rng.uniform(-1.2, 1.2) * dlim
        u = pid.update(rng.normal(0, 0.1), rng.normal(0, 0.2), delta, TS)
        assert math.isfinite(u) and abs(u) <= lim.steer_rate_limit
        if abs(delta) <= dlim:
            assert abs(delta + u * TS) <= dlim + 1e-12
        else:
            assert u * np.sign(delta) <= 0.0


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("slot", ["phi_ref", "phi_meas", "delta_meas", "dt"])
def test_non_finite_input_rejected_state_unchanged(bad, slot):
    pid = BalancePid()
    twin = BalancePid()
    for p in (pid, twin):
        p.update(0.0, 0.01, 0.0)
    args = {"phi_ref": 0.0, "phi_meas": 0.02, "delta_meas": 0.0, "dt": TS}
    args[slot] = bad
    before = pid.diagnostics
    with pytest.raises(BalanceInputError, match=slot):
        pid.update(**args)
    assert pid.diagnostics == before
    assert pid.update(0.0, 0.02, 0.0) == twin.update(0.0, 0.02, 0.0)


def test_other_invalid_inputs():
    pid = BalancePid()
    with pytest.raises(BalanceInputError):
        pid.update(0.0, 0.0, dt=0.0)
    with pytest.raises(BalanceInputError):
        pid.update("x", 0.0)
    with pytest.raises(BalanceInputError):  # finite but overflowing
        pid.update(1e308, -1e308)
    assert pid.diagnostics.step == 0
    with pytest.raises(BalanceInputError):
        BalancePid(Gains(math.nan, 0, 0, 1))
    with pytest.raises(BalanceInputError):
        BalancePid(Gains(-1, -1, -1, 0.0))
    with pytest.raises(BalanceInputError):
        BalanceLimits(steer_rate_limit=math.inf)
    with pytest.raises(BalanceInputError):
        BalanceOptions(anti_windup="magic")


def test_config_yaml_matches_defaults():
    pid = BalancePid.from_yaml(str(PKG / "config" / "balance.yaml"))
    assert pid.gains == table2_gains()
    assert pid.limits == BalanceLimits()
    assert pid.options == BalanceOptions()
    with pytest.raises(BalanceInputError):
        BalancePid.from_dict({"gainz": {}})
    with pytest.raises(BalanceInputError):
        BalancePid.from_dict({"gains": {"kp": 1.0}})
    with pytest.raises(BalanceInputError):
        BalancePid.from_dict({"options": {"Tss": 0.01}})
    assert BalancePid.from_dict({"gains": {"Kp": -50.0}}).gains.Kp == -50.0


def test_dt_changes_coefficients():
    a = BalancePid()
    a.update(0.0, 0.0, None, 0.02)
    a.update(0.0, 0.01, None, 0.02)
    assert a.diagnostics.d == pytest.approx(-G.Kd * 1.5 / 0.02 * 0.01)


def _linear_sampled_loop(pid: BalancePid, v_kmh: float, n: int) -> np.ndarray:
    """Exact ZOH model of Eq. 12 at 100 Hz driven by the controller object itself."""
    Ad, Bd, C, _ = c2d_zoh(roll_with_motor_ss(BikeParams(), kmh_to_ms(v_kmh)), TS)
    x = np.array([0.0, 0.0, 1e-3, 0.0])  # small lean: linear, no limits hit
    pid.reset()
    phi = np.empty(n)
    for k in range(n):
        phi[k] = (C @ x)[0]
        u = pid.update(0.0, phi[k], None, TS)
        x = Ad @ x + Bd[:, 0] * u
    return phi


@pytest.mark.parametrize("v_kmh", [10.0, 14.0, 20.0])
def test_default_sampled_linear_loop_is_stable(v_kmh):
    phi = _linear_sampled_loop(BalancePid(), v_kmh, 3000)
    assert np.max(np.abs(phi[-500:])) < 1e-9


def test_tustin_sampled_loop_unstable_at_20kmh():
    """Why the default is not Tustin: with Table II, 100 Hz and ZOH it diverges at 20 km/h."""
    phi = _linear_sampled_loop(BalancePid(options=BalanceOptions(derivative="tustin")), 20.0,
                               3000)
    assert np.max(np.abs(phi[-500:])) > 1e-3


def test_core_never_imports_rclpy():
    code = ("import sys; import bike_balance, bike_balance.pid, bike_balance.pso, "
            "bike_balance.tuning, bike_balance.cli, bike_balance.closed_loop, "
            "bike_balance.balance_loop; "
            "sys.exit('rclpy' in sys.modules)")
    env_path = [str(PKG), str(PKG.parent / "bike_model")]
    res = subprocess.run([sys.executable, "-c", code], env={"PYTHONPATH": ":".join(env_path)},
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    for f in (PKG / "bike_balance").glob("*.py"):
        if f.name.endswith("_node.py"):  # the thin ROS wrappers
            continue
        assert "import rclpy" not in f.read_text() and "from rclpy" not in f.read_text()


def test_lean_rate_derivative_is_filtered_kd_times_rate():
    """derivative_input 'lean_rate': d_k = a d_{k-1} - Kd (1 - a) rate_k with a = exp(-N Ts),
    the zero-order-hold discretisation of Kd N s / (s + N) driven by the measured rate."""
    pid = BalancePid(G, WIDE, BalanceOptions(derivative_input="lean_rate", anti_windup="none"))
    pid.reset()
    a = math.exp(-G.N * TS)
    d = 0.0
    rng = np.random.default_rng(11)
    for rate in rng.normal(size=50):
        pid.update(0.0, 0.0, None, TS, phi_rate_meas=float(rate))
        d = a * d - G.Kd * (1 - a) * rate
        assert pid.diagnostics.d == pytest.approx(d, rel=1e-12, abs=1e-15)
    # a constant rate settles at -Kd * rate, the continuous D term's steady state
    for _ in range(2000):
        pid.update(0.0, 0.0, None, TS, phi_rate_meas=0.3)
    assert pid.diagnostics.d == pytest.approx(-G.Kd * 0.3, rel=1e-9)
    with pytest.raises(BalanceInputError, match="phi_rate_meas"):
        pid.update(0.0, 0.0, None, TS)
    with pytest.raises(BalanceInputError, match="phi_rate_meas"):
        pid.update(0.0, 0.0, None, TS, phi_rate_meas=math.nan)


def test_setpoint_slew_ramps_a_jump():
    """setpoint_slew 0.5 rad/s: a 5 deg setpoint jump reaches the P term as a 0.005 rad/sample
    ramp (phi* - phi)."""
    pid = BalancePid(G, WIDE, BalanceOptions(setpoint_slew=0.5, anti_windup="none"))
    pid.reset()
    pid.update(0.0, 0.0)
    jump = math.radians(5)
    refs = []
    for _ in range(25):
        pid.update(jump, 0.0)
        refs.append(pid.diagnostics.phi_ref)
    steps = np.diff([0.0] + refs)
    n_ramp = int(jump // 0.005)
    np.testing.assert_allclose(steps[:n_ramp], 0.005, rtol=1e-12)
    assert refs[-1] == pytest.approx(jump)
    with pytest.raises(BalanceInputError, match="setpoint_slew"):
        BalanceOptions(setpoint_slew=-1.0)
    with pytest.raises(BalanceInputError, match="derivative_input"):
        BalanceOptions(derivative_input="rate")
