"""The lockstep contract (bike_common.lockstep) against the message definitions and the
tick grid the plant publishes on."""

import pytest

from bike_common import lockstep


@pytest.mark.ros   # bike_msgs comes from the built workspace
def test_the_commanding_mpc_statuses_are_the_ones_the_message_says_command():
    from bike_msgs.msg import MpcStatus

    commanding = {MpcStatus.STATUS_SOLVED, MpcStatus.STATUS_FALLBACK,
                  MpcStatus.STATUS_SAFE_STOP, MpcStatus.STATUS_GOAL}
    silent = {MpcStatus.STATUS_NO_PATH, MpcStatus.STATUS_NO_STATE, MpcStatus.STATUS_STANDBY}
    assert all(lockstep.mpc_commands(s) for s in commanding)
    assert not any(lockstep.mpc_commands(s) for s in silent)


def test_grids_on_the_10_ms_ticks():
    ticks = [1_000_000_000 + 10_000_000 * k for k in range(20)]   # /clock starts at 1 s
    assert [t for t in ticks if lockstep.on_mpc_grid(t)] == [1_000_000_000, 1_100_000_000]
    assert sum(lockstep.on_supervisor_grid(t) for t in ticks) == 4


def test_a_drop_notice_names_its_nodes():
    # the plant writes ",".join(names); none dropped is the empty string
    assert lockstep.dropped_nodes("mpc_node,estimator_node") == {"mpc_node", "estimator_node"}
    assert lockstep.dropped_nodes("") == frozenset()
    assert lockstep.dropped_nodes(" supervisor , ,recorder") == {"supervisor", "recorder"}
    assert "mpc" not in lockstep.dropped_nodes("mpc_node")   # whole names, not substrings
