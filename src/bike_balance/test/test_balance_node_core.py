"""BalanceLoop (the balance node's supervision, no rclpy): gating, watchdog, setpoint ramp,
triggers, bumpless reconfiguration."""

import math

import pytest

from bike_balance.balance_loop import (
    STATE_ERROR,
    STATE_NO_TRACKING,
    STATE_OK,
    BalanceLoop,
    LoopConfig,
    StateSample,
)
from bike_balance.pid import BalanceInputError, BalancePid, Gains

MS = 1_000_000
T0 = 1_700_000_000 * 1_000_000_000  # a wall-clock-like epoch in ns


def _s(k, phi=0.01, delta=0.0, dt_ms=10):
    return StateSample(T0 + k * dt_ms * MS, phi, delta)


def _loop(**cfg):
    return BalanceLoop(BalancePid(), LoopConfig(**cfg))


def test_each_used_state_is_answered_at_once_with_the_pid_of_the_core():
    loop, ref = _loop(), BalancePid()
    for k in range(50):
        loop.on_tracking(0.05, T0 + k * 10 * MS)
        phi = 0.02 * math.sin(0.1 * k)
        cmd = loop.on_state(_s(k, phi, 0.01), T0 + k * 10 * MS + 2 * MS)
        u = ref.update(0.05, phi, 0.01, 0.01)
        assert cmd.enable and cmd.state == STATE_OK
        assert cmd.steer_rate == pytest.approx(u, rel=1e-9, abs=1e-12)
        assert cmd.state_stamp_ns == T0 + k * 10 * MS
        assert cmd.lean_setpoint == 0.05 and cmd.lean_measured == phi
    assert loop.states_used == 50 and loop.started


def test_dt_is_the_difference_of_the_state_stamps():
    loop, ref = _loop(), BalancePid()
    stamps = [0, 10, 20, 35, 45, 70]  # a late state and a missing one
    prev = None
    for ms in stamps:
        cmd = loop.on_state(StateSample(T0 + ms * MS, 0.03, 0.0), T0 + ms * MS)
        dt = 0.01 if prev is None else (ms - prev) * 1e-3
        assert cmd.steer_rate == pytest.approx(ref.update(0.0, 0.03, 0.0, dt), rel=1e-9)
        prev = ms


@pytest.mark.parametrize("field", ["phi", "delta"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_states_are_not_used_and_counted(field, bad):
    loop = _loop()
    loop.on_state(_s(0), T0)
    s = _s(1)
    setattr(s, field, bad)
    assert loop.on_state(s, T0 + 10 * MS) is None
    assert loop.on_state(_s(2), T0 + 20 * MS, finite=False) is None
    assert loop.rejected_nan == 2 and loop.states_used == 1
    cmd = loop.on_state(_s(3), T0 + 30 * MS)
    assert cmd.enable and math.isfinite(cmd.steer_rate)


def test_invalid_fallen_stale_future_and_out_of_order_states_are_not_used():
    loop = _loop()
    assert loop.on_state(_s(0), T0, valid=False) is None
    assert loop.on_state(_s(0), T0, fallen=True) is None
    assert loop.rejected_invalid == 2
    assert loop.on_state(_s(0), T0 + 51 * MS) is None          # 51 ms old
    assert loop.on_state(_s(10), T0 + 40 * MS) is None         # 60 ms in the future
    assert loop.rejected_stale == 2
    assert loop.on_state(_s(0), T0 + 50 * MS) is not None      # exactly the limit: used
    assert loop.on_state(_s(0), T0 + 10 * MS) is None          # duplicate
    assert loop.on_state(StateSample(T0 - 5 * MS, 0.0, 0.0), T0 + 10 * MS) is None  # older
    assert loop.rejected_order == 2 and loop.rejected_stale == 2


def test_nothing_to_publish_before_the_first_used_state():
    loop = _loop()
    for k in range(20):
        assert loop.tick(T0 + k * 10 * MS) is None
    loop.on_state(_s(0), T0, valid=False)
    assert loop.tick(T0 + 500 * MS) is None
    assert not loop.started and loop.rejected_stale == 0


def test_watchdog_zeroes_the_command_after_the_timeout_every_period_and_restarts_clean():
    loop = _loop()
    for k in range(30):
        loop.on_state(_s(k, 0.05), T0 + k * 10 * MS)
    assert loop.pid.diagnostics.i != 0.0
    last = T0 + 29 * 10 * MS
    assert loop.tick(last + 50 * MS) is None                   # at the limit: still fresh
    zeros = [loop.tick(last + (50 + 10 * j) * MS + 1) for j in range(1, 6)]
    for z in zeros:
        assert z.enable is False and z.steer_rate == 0.0 and z.state == STATE_ERROR
        assert z.state_stamp_ns == 0
    assert loop.rejected_stale == 5 and loop.errors_entered == 1 and loop.mode == STATE_ERROR
    # recovery: a clean PID (no integral carried over), first dt = Ts
    cmd = loop.on_state(StateSample(last + 200 * MS, 0.05, 0.0), last + 200 * MS)
    assert cmd.enable and cmd.state == STATE_NO_TRACKING
    assert cmd.steer_rate == pytest.approx(BalancePid().update(0.0, 0.05, 0.0, 0.01))
    assert loop.tick(last + 210 * MS) is None


def test_fresh_tracking_sets_the_setpoint_clamped_and_nan_tracking_is_refused():
    loop = _loop(max_lean_setpoint=0.3)
    assert loop.on_tracking(0.5, T0)
    assert loop.on_state(_s(0), T0).lean_setpoint == 0.3
    assert loop.on_tracking(-0.7, T0 + 10 * MS)
    assert loop.on_state(_s(1), T0 + 10 * MS).lean_setpoint == -0.3
    assert not loop.on_tracking(math.nan, T0 + 20 * MS)
    assert loop.rejected_tracking == 1
    assert loop.on_state(_s(2), T0 + 20 * MS).lean_setpoint == -0.3


def test_stale_tracking_ramps_the_setpoint_to_zero_at_the_ramp_rate():
    loop = _loop(setpoint_ramp_rate=0.5, tracking_timeout_s=0.3)
    loop.on_tracking(0.1, T0)
    sps, states = [], []
    for k in range(80):
        cmd = loop.on_state(_s(k), T0 + k * 10 * MS)
        sps.append(cmd.lean_setpoint)
        states.append(cmd.state)
    assert sps[:31] == [0.1] * 31 and set(states[:31]) == {STATE_OK}   # <= 300 ms old
    ramp = sps[31:]
    assert ramp[0] == pytest.approx(0.1 - 0.005)                       # 0.5 rad/s * 10 ms
    assert all(b < a or b == 0.0 for a, b in zip(ramp[:-1], ramp[1:], strict=True))
    assert ramp[19] == pytest.approx(0.0, abs=1e-12) and ramp[-1] == 0.0
    assert set(states[31:]) == {STATE_NO_TRACKING}
    assert loop.stale_tracking == 49
    # tracking back: the setpoint follows the command again at once
    loop.on_tracking(-0.05, T0 + 800 * MS)
    assert loop.on_state(_s(80), T0 + 800 * MS).lean_setpoint == -0.05


def test_ramp_from_a_negative_setpoint_and_no_tracking_at_all():
    loop = _loop(setpoint_ramp_rate=1.0)
    loop.on_tracking(-0.02, T0 - 400 * MS)                             # already stale
    loop.setpoint = -0.02
    cmd = loop.on_state(_s(0), T0)
    assert cmd.lean_setpoint == pytest.approx(-0.01) and cmd.state == STATE_NO_TRACKING
    assert loop.on_state(_s(1), T0 + 10 * MS).lean_setpoint == 0.0
    fresh = _loop()
    assert fresh.on_state(_s(0), T0).lean_setpoint == 0.0


def test_timer_trigger_controls_in_tick_once_per_new_state():
    loop, ref = _loop(trigger="timer"), BalancePid()
    assert loop.on_state(_s(0, 0.02), T0) is None
    cmd = loop.tick(T0 + 4 * MS)
    assert cmd.enable and cmd.steer_rate == pytest.approx(ref.update(0.0, 0.02, 0.0, 0.01))
    assert cmd.state_stamp_ns == T0
    assert loop.tick(T0 + 14 * MS) is None                             # no new state
    loop.on_state(_s(1, 0.03), T0 + 15 * MS)
    loop.on_state(_s(2, 0.04), T0 + 22 * MS)                           # two before a tick
    cmd = loop.tick(T0 + 24 * MS)
    assert cmd.state_stamp_ns == _s(2).stamp_ns
    assert cmd.steer_rate == pytest.approx(ref.update(0.0, 0.04, 0.0, 0.02))
    assert loop.tick(T0 + 100 * MS).enable is False                    # watchdog too


def test_configure_with_new_gains_is_bumpless():
    loop = _loop()
    for k in range(40):
        u_prev = loop.on_state(_s(k, 0.02), T0 + k * 10 * MS).steer_rate
    i_before = loop.pid.diagnostics.i
    loop.configure(BalancePid(Gains(-82.6193, -69.4433, -22.4138, 234.4655)),
                   loop.with_config(state_timeout_s=0.1))
    assert loop.cfg.state_timeout_s == 0.1
    u = loop.on_state(_s(40, 0.02), T0 + 400 * MS).steer_rate
    assert loop.pid.diagnostics.i == pytest.approx(i_before + (-69.4433) * 0.01 * -0.02)
    assert abs(u - u_prev) < 0.05


def test_steer_protection_can_be_switched_off():
    on, off = _loop(), _loop(steer_protection=False)
    delta = math.pi / 3 - 0.02                                          # at the protection
    assert on.on_state(_s(0, 0.1, delta), T0).steer_rate == 0.0        # outward: clamped
    assert off.on_state(_s(0, 0.1, delta), T0).steer_rate > 0.0
    assert on.on_state(_s(1, -0.1, delta), T0 + 10 * MS).steer_rate < 0.0  # inward: passes


@pytest.mark.parametrize("kwargs", [{"Ts": 0.0}, {"state_timeout_s": -1.0},
                                    {"tracking_timeout_s": math.nan},
                                    {"setpoint_ramp_rate": 0.0}, {"max_lean_setpoint": -0.1},
                                    {"trigger": "sometimes"}])
def test_invalid_loop_config_is_refused(kwargs):
    with pytest.raises(BalanceInputError):
        LoopConfig(**kwargs)


def test_tracking_freshness_is_aged_on_the_monotonic_arrival_across_a_clock_step():
    """The sensor clock stepped by +10 s (``bike faults run --fault clock-jump:10``): the
    states (and the node clock the loop re-bases to) are 10 s ahead of the MPC's header
    stamps. With the monotonic arrival times the commands are fresh (the graph ride followed
    no curve any more before this: every command looked 10 s old); a command that really
    stops arriving still goes stale after tracking_timeout_s (0.3 s)."""
    loop = _loop()
    jump = 10_000 * MS
    mono0 = 5_000 * MS
    for k in range(60):   # 0.6 s at 100 Hz; the step at k = 20
        stamp = T0 + k * 10 * MS + (jump if k >= 20 else 0)
        mono = mono0 + k * 10 * MS
        if k < 40:   # the MPC's stamps stay on the old base; then it goes silent
            loop.on_tracking(0.05, T0 + k * 10 * MS, mono)
        cmd = loop.on_state(StateSample(stamp, 0.01, 0.0), stamp, mono_ns=mono)
        if cmd is None:
            continue
        if k < 40 + 30:
            assert cmd.state == STATE_OK and cmd.lean_setpoint == 0.05, k
    # 0.3 s after the last command (k = 39): stale, the setpoint ramps to zero
    stamp, mono = T0 + jump + 71 * 10 * MS, mono0 + 71 * 10 * MS
    cmd = loop.on_state(StateSample(stamp, 0.01, 0.0), stamp, mono_ns=mono)
    assert cmd is not None and cmd.state == STATE_NO_TRACKING
