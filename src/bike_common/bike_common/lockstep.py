"""The lockstep contract shared by the plant, the estimator, balance and the MPC (no rclpy).

In a lockstep ride (``bike run --lockstep``, docs/graph.md) every stamp lies on the plant's
10 ms tick grid; the MPC answers the states on its 100 ms grid, the supervisor the states on
its 50 ms grid. A node waiting for the MPC's answer to a grid state is released by the
tracking command, or by an MPC status that commands nothing (then nothing else will come).
"""

from __future__ import annotations

__all__ = ["MPC_GRID_NS", "SUPERVISOR_GRID_NS", "dropped_nodes", "mpc_commands",
           "on_mpc_grid", "on_supervisor_grid"]

#: the MPC's sample time Ts on the stamps [ns] (Table III: 0.1 s)
MPC_GRID_NS = 100_000_000
#: the supervisor's status period on the stamps [ns] (20 Hz)
SUPERVISOR_GRID_NS = 50_000_000

#: bike_msgs/MpcStatus values after which a TrackingCommand follows: SOLVED, FALLBACK,
#: SAFE_STOP, GOAL (NO_PATH, NO_STATE and STANDBY command nothing)
_COMMANDING = frozenset({0, 1, 2, 3})


def mpc_commands(status: int) -> bool:
    """True when an MpcStatus with this ``status`` is followed by a tracking command."""
    return int(status) in _COMMANDING


def on_mpc_grid(stamp_ns: int) -> bool:
    """True for a state stamp the MPC answers in lockstep."""
    return stamp_ns % MPC_GRID_NS == 0


def on_supervisor_grid(stamp_ns: int) -> bool:
    """True for a state stamp the supervisor answers in lockstep."""
    return stamp_ns % SUPERVISOR_GRID_NS == 0


def dropped_nodes(text: str) -> frozenset[str]:
    """The node names of a ``/bike/lockstep/dropped`` notice (``std_msgs/String``: names
    separated by commas, as the plant writes them; blanks and empty items ignored)."""
    return frozenset(n.strip() for n in str(text).split(",") if n.strip())
