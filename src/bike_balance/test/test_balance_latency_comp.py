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


def test_release_time_is_the_stamp_plus_the_release_age_and_the_pid_predicts_to_it():
    cfg = LoopConfig(actuation_delay_s=0.003, release_age_s=0.004)
    loop, cmd = _first_command(cfg, 0.01, 0.5, age_ms=1)
    assert loop.release_ns(1000 * MS) == 1004 * MS
    # the command leaves 4 ms after the stamp, not at the 1 ms arrival: predicted over 4 + 3
    assert loop.compensation_s == pytest.approx(0.007)
    ref, ref_cmd = _first_command(LoopConfig(latency_compensation=False),
                                  0.01 + 0.5 * 0.007, 0.0, age_ms=1)
    assert cmd.steer_rate == pytest.approx(ref_cmd.steer_rate, rel=1e-12)
    # a state that arrives after its release time: published at once, predicted over its age
    late, _ = _first_command(cfg, 0.01, 0.5, age_ms=6)
    assert late.compensation_s == pytest.approx(0.009)


def test_loop_period_is_counted_between_release_times():
    loop = BalanceLoop(config=LoopConfig(release_age_s=0.004))
    loop.on_tracking(0.0, 0)
    periods = []
    for k, arrival_ms in enumerate([1.0, 3.5, 0.5, 2.0]):   # varying chain latency
        stamp = (1000 + 10 * k) * MS
        periods.append(loop.on_state(StateSample(stamp, 0.0, 0.0, 0.0),
                                     stamp + int(arrival_ms * MS)).loop_period)
    assert periods[1:] == pytest.approx([0.01] * 3)


@pytest.mark.parametrize("bad", [-0.001, math.nan, 0.05, 0.2])
def test_release_age_out_of_range_is_refused(bad):
    with pytest.raises(BalanceInputError, match="release_age_s"):
        LoopConfig(release_age_s=bad, state_timeout_s=0.05)
