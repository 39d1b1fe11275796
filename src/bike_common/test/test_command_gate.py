"""The consumers' command gate (bike_common.command_gate) with an injected monotonic clock.

Expected values come from the GateConfig defaults: status timeout 200 ms, speed-command
timeout 300 ms, own deceleration 1 m/s^2, lean-limit ramp 10 deg/s.
"""

import math

import pytest

from bike_common.command_gate import (
    STARTUP,
    STOPPED,
    STOPPING,
    TRACKING,
    CommandGate,
    GateConfig,
)


def test_without_supervisor_the_speed_command_passes_and_times_out_into_a_ramp():
    g = CommandGate(now=0.0)
    assert g.speed(0.0) is None            # nothing commanded: the drive keeps what it has
    g.on_speed(4.0, 0.0)
    assert g.speed(0.1) == 4.0
    assert g.effective_mode(0.25) is None  # no supervisor involved
    # no speed command for 300 ms: decelerate at 1 m/s^2 from the last applied speed, from
    # the instant the command became overdue (0.3 s)
    assert g.speed(0.31) == pytest.approx(3.99)
    assert g.reason == "speed_timeout" and g.own_stops == 1
    assert g.speed(1.3) == pytest.approx(3.0)
    assert g.speed(10.0) == 0.0
    g.on_speed(2.0, 10.0)                  # commands are back: followed again
    assert g.speed(10.01) == 2.0 and g.reason == ""


def test_supervisor_limits_speed_and_lean():
    g = CommandGate(now=0.0)
    g.on_status(TRACKING, math.inf, math.radians(5.0), 0.0)
    g.on_speed(4.0, 0.0)
    assert g.speed(0.05) == 4.0
    assert g.lean(math.radians(20.0), 0.05) == pytest.approx(math.radians(5.0))
    g.on_status(STOPPING, 2.5, 0.0, 0.1)
    assert g.speed(0.15) == 2.5 and g.lean(0.3, 0.15) == 0.0


def test_supervisor_lost_for_200ms_is_an_own_stop():
    g = CommandGate(now=0.0)
    g.on_status(TRACKING, math.inf, math.radians(20.0), 0.0)
    g.on_speed(5.0, 0.0)
    assert g.speed(0.1) == 5.0
    g.on_speed(5.0, 0.15)
    assert g.effective_mode(0.19) == TRACKING
    assert g.effective_mode(0.21) == STOPPING and g.reason == "supervisor_lost"
    g.on_speed(5.0, 0.25)   # the MPC still commands 5 m/s: the own ramp (from 0.2 s) wins
    assert g.speed(1.2) == pytest.approx(4.0)
    assert g.lean(math.radians(30.0), 1.2) == pytest.approx(math.radians(10.0))
    assert g.lean(0.5, 3.0) == 0.0


def test_require_supervisor_stops_without_ever_seeing_one():
    g = CommandGate(GateConfig(require_supervisor=True), now=0.0)
    assert g.speed(0.1, fallback=4.0) is None   # within the first 200 ms: no change
    assert g.speed(1.2, fallback=4.0) == pytest.approx(3.0)
    g2 = CommandGate(now=0.0)   # not required, never seen: nothing changes
    assert g2.speed(5.0, fallback=4.0) is None


def test_bad_inputs_are_counted():
    g = CommandGate(now=0.0)
    assert not g.on_speed(math.nan, 0.0)
    assert not g.on_speed(-1.0, 0.0)
    assert not g.on_status(9, 1.0, 0.1, 0.0)
    assert not g.on_status(TRACKING, math.nan, 0.1, 0.0)
    assert g.rejected == 4 and g.speed(0.1) is None
    with pytest.raises(ValueError):
        GateConfig(decel_m_s2=0.0)


def test_a_stop_latches_until_the_operators_arm():
    """Issue 25 item 2: a milder status after a stop keeps the stop (limits only go down)
    until the session's arm_seq shows an arm made after the stop."""
    g = CommandGate(now=0.0)
    assert g.on_status(TRACKING, math.inf, 0.3, 0.0, session=7, arm_seq=1)
    assert g.on_status(STOPPING, 2.0, 0.1, 0.1, session=7, arm_seq=1) and g.latched
    assert g.on_status(TRACKING, math.inf, 0.3, 0.2, session=7, arm_seq=1)   # no new arm
    assert (g.mode, g.speed_limit, g.lean_limit, g.unarmed) == (STOPPING, 2.0, 0.1, 1)
    assert not g.status_lost(0.3)          # the supervisor is alive: no own stop on top
    assert g.on_status(STOPPED, 0.0, 0.0, 0.3, session=7, arm_seq=1) and g.mode == STOPPED
    assert g.on_status(STARTUP, math.inf, 0.0, 0.4, session=7, arm_seq=2)     # armed
    assert not g.latched and g.mode == STARTUP
    assert g.on_status(TRACKING, math.inf, 0.3, 0.5, session=7, arm_seq=2)
    assert (g.mode, g.lean_limit) == (TRACKING, 0.3)


def test_only_one_supervisor_is_followed_until_the_operator_arms_another():
    """A second publisher (bike bag play, a restarted supervisor) is refused and counted; a
    session whose arm the gate saw happen is followed from then on."""
    g = CommandGate(now=0.0)
    assert g.on_status(STOPPED, 0.0, 0.0, 0.0, session=1, arm_seq=3)
    for t, seq in ((0.1, 5), (0.2, 5)):    # a replayed ride's statuses: an old arm
        assert not g.on_status(TRACKING, math.inf, 0.5, t, session=2, arm_seq=seq)
    assert g.foreign == 2 and g.mode == STOPPED and g.latched
    assert g.on_status(STARTUP, math.inf, 0.0, 0.3, session=2, arm_seq=6)      # armed now
    assert g.session == 2 and not g.latched and g.mode == STARTUP
    assert not g.on_status(TRACKING, math.inf, 0.5, 0.4, session=1, arm_seq=3)  # the old one
