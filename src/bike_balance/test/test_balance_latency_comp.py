"""Latency compensation of BalanceLoop: the PID sees the lean predicted to actuation."""

import math

import pytest

from bike_balance.balance_loop import BalanceLoop, LoopConfig, StateSample
from bike_balance.pid import BalanceInputError

MS = 1_000_000


def _first_command(cfg, phi, phi_dot, age_ms):
    loop = BalanceLoop(config=cfg)
    loop.on_tracking(0.0, 0)
    stamp = 1000 * MS
    cmd = loop.on_state(StateSample(stamp, phi, 0.0, phi_dot), stamp + age_ms * MS)
    return loop, cmd


def test_prediction_horizon_is_age_plus_actuation_delay():
    cfg = LoopConfig(actuation_delay_s=0.003)
    loop, cmd = _first_command(cfg, 0.01, 0.5, age_ms=4)
    assert loop.compensation_s == pytest.approx(0.007)
    # the PID saw phi + phi_dot * 7 ms: compare with a loop fed that lean directly
    ref, ref_cmd = _first_command(LoopConfig(latency_compensation=False),
                                  0.01 + 0.5 * 0.007, 0.0, age_ms=4)
    assert cmd.steer_rate == pytest.approx(ref_cmd.steer_rate, rel=1e-12)
    assert cmd.lean_measured == 0.01  # status reports the measured lean


def test_horizon_capped_and_off_switch():
    loop, _ = _first_command(LoopConfig(max_compensation_s=0.01), 0.0, 1.0, age_ms=40)
    assert loop.compensation_s == pytest.approx(0.01)
    off, cmd = _first_command(LoopConfig(latency_compensation=False), 0.02, 5.0, age_ms=4)
    ref, ref_cmd = _first_command(LoopConfig(latency_compensation=False), 0.02, 0.0, age_ms=4)
    assert cmd.steer_rate == ref_cmd.steer_rate


def test_age_is_smoothed_so_jitter_does_not_reach_the_derivative():
    loop = BalanceLoop(config=LoopConfig(age_smoothing=0.1))
    loop.on_tracking(0.0, 0)
    ages = [2, 12, 2, 12, 2, 12, 2, 12]
    for k, age in enumerate(ages):
        stamp = (1000 + 10 * k) * MS
        loop.on_state(StateSample(stamp, 0.0, 0.0, 0.1), stamp + age * MS)
    assert 0.002 < loop.age_s < 0.008  # an average, not the last sample's 12 ms


def test_nan_lean_rate_rejected_and_bad_config_refused():
    loop = BalanceLoop()
    assert loop.on_state(StateSample(MS, 0.0, 0.0, math.nan), MS) is None
    assert loop.rejected_nan == 1
    with pytest.raises(BalanceInputError):
        LoopConfig(actuation_delay_s=-0.001)
    with pytest.raises(BalanceInputError):
        LoopConfig(age_smoothing=0.0)
