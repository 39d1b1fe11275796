"""bike_common.lockstep.Lockstep: what answers a tick (expected: the rules of its docstring)."""

import pytest

from bike_common.lockstep import Lockstep

T = 1_230_000_000          # a tick off the MPC grid
G = 1_300_000_000          # a tick on it


def test_a_tick_is_answered_by_the_command_of_its_state_once():
    ls = Lockstep(1.0)
    ls.wait_for(T, by_command=True, wall=0.0)
    assert not ls.on_command(T - 10_000_000)        # the previous tick's: late, not this one
    assert ls.on_command(T)
    assert not ls.on_command(T)                      # once
    assert (ls.ticks, ls.late) == (1, 2)


def test_held_ticks_are_answered_by_the_state_and_fallback_commands_by_arrival():
    ls = Lockstep(1.0)
    ls.wait_for(T, by_command=False, wall=0.0)
    assert not ls.on_state(T + 1) and ls.on_state(T)
    ls.wait_for(T, by_command=True, wall=0.0)
    assert not ls.on_state(T)                        # riding: the state is not the answer
    assert ls.on_command(0)                          # the IMU fallback's command (no stamp)


def test_mpc_ticks_need_the_mpc_status_and_its_command():
    ls = Lockstep(1.0)
    ls.wait_for(G, by_command=True, wall=0.0, mpc=True)
    assert not ls.on_command(G)
    assert ls.missing() == "mpc_status"
    assert not ls.on_mpc_status(G, commanded=True)
    assert ls.missing() == "tracking"
    assert ls.on_tracking(G)
    ls.wait_for(G + 100_000_000, by_command=True, wall=0.0, mpc=True)
    assert not ls.on_mpc_status(G + 100_000_000, commanded=False)   # standby: no command
    assert ls.on_command(G + 100_000_000)


def test_a_tracking_command_ahead_of_its_tick_is_kept():
    ls = Lockstep(1.0)
    assert not ls.on_tracking(G)        # between two ticks (before the plant's wait_for)
    ls.wait_for(G, by_command=True, wall=0.0, mpc=True)
    assert not ls.on_command(G)
    assert ls.on_mpc_status(G, commanded=True)


def test_the_timeout_names_the_silent_node():
    ls = Lockstep(0.5)
    ls.wait_for(G, by_command=True, wall=10.0, mpc=True)
    assert ls.overdue(10.4) is None
    assert "mpc_node is silent" in ls.overdue(10.6)
    ls.on_mpc_status(G, commanded=False)
    assert "balance_node is silent" in ls.overdue(10.6)
    ls.wait_for(T, by_command=False, wall=0.0)
    assert "estimator_node is silent" in ls.overdue(0.6)
    with pytest.raises(ValueError):
        Lockstep(0.0)


def test_a_tick_without_its_imu_sample_waits_for_nothing():
    """An IMU fault: no state, so no answer; the wait ends, an answer after it is late."""
    ls = Lockstep(0.5)
    ls.wait_for(G, by_command=True, wall=0.0, mpc=True, supervisor=True)
    ls.unanswerable()
    assert ls.overdue(100.0) is None and ls.unanswered == 1 and ls.ticks == 0
    assert not ls.on_command(G) and ls.late == 1
    ls.unanswerable()                  # no tick waited for: nothing to count
    assert ls.unanswered == 1


def test_a_dropped_node_is_waited_for_no_more():
    """A kill in lockstep (bike faults run --lockstep): once the MPC and the supervisor are
    dropped, a grid tick is answered by balance's command alone."""
    ls = Lockstep(1.0)
    ls.wait_for(G, by_command=True, wall=0.0, mpc=True, supervisor=True)
    assert not ls.on_command(G)                      # both still waited for
    ls.drop(["mpc_node", "supervisor"])
    ls.wait_for(G + 100_000_000, by_command=True, wall=0.0, mpc=True, supervisor=True)
    assert ls.on_command(G + 100_000_000)
    ls.drop(["recorder"])                            # nothing waited for it anyway
    ls = Lockstep(1.0)
    ls.drop(["estimator_node"])   # balance answers each IMU sample; no state, no MPC answer
    ls.wait_for(G, by_command=False, wall=0.0, mpc=True)
    assert not ls.on_state(G) and not ls.on_command(G - 10_000_000)
    assert ls.on_command(G)
    for bad in (["balance_node"], ["bogus"]):
        with pytest.raises(ValueError, match="cannot go on without"):
            ls.drop(bad)
