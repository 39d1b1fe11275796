"""The lockstep contract shared by the plant (or the CAN bridge), the estimator, balance, the MPC
and the supervisor (no rclpy).

In a lockstep ride (``bike run --lockstep``, docs/graph.md) every stamp lies on the plant's
10 ms tick grid; the MPC answers the states on its 100 ms grid, the supervisor the states on
its 50 ms grid. A node waiting for the MPC's answer to a grid state is released by the
tracking command, or by an MPC status that commands nothing (then nothing else will come).

:class:`Lockstep` is what the stepping side waits for (the sim plant node with ``lockstep``
true, or the CAN bridge in front of a lockstep virtual ECU): the answers of the tick it has
published, matched by stamp, with a wall-clock timeout that names what is missing. The node
feeds it stamps, statuses and the wall time.

A tick is answered by

* the balance node: the steer command whose ``state_stamp`` is the tick's (in lockstep the
  balance node stamps every answer, its IMU fallback's too; a command with no state stamp, 0,
  from another publisher, answers the tick it arrives in); while the launcher still holds
  the bike (no steer command yet) the estimator's state of that stamp stands in for it (the
  balance node answers valid states only);
* on the MPC's ticks (the stamp on its grid) also the MPC: its status of that stamp and, when
  that status says it commanded, its tracking command answering the same state;
* on the supervisor's ticks also the supervisor's status of that stamp.

A tick without an IMU sample (an IMU fault) has no state, so nothing answers it
(:meth:`Lockstep.unanswerable`): the plant goes on with the commands it holds.

So every input a node uses at tick ``i`` (a command, a status) has arrived before the plant
publishes tick ``i + 1``.

A node the ride goes on without (a ``kill`` fault in lockstep, ``bike faults run
--lockstep``) is dropped (:meth:`Lockstep.drop`) while the plant holds between two answered
ticks: from then on no tick waits for what only it would send (``mpc_node``: the MPC's
answers; ``supervisor``: its statuses; ``recorder``: nothing waited for it;
``estimator_node``: its states, and the MPC's answers to them: balance then answers each
tick's IMU sample with a command of that stamp, the supervisor the samples on its grid).
"""

from __future__ import annotations

import math

from bike_common import topics

__all__ = ["ANSWERS", "DROPPABLE", "Lockstep", "MPC_GRID_NS", "SAMPLES", "SILENT",
           "SUPERVISOR_GRID_NS", "dropped_nodes", "missing_peers", "mpc_commands",
           "on_mpc_grid", "on_supervisor_grid", "start_reply"]

#: the stepper's tick 0 waits for a reader of each of these (what it publishes per tick) ...
SAMPLES = (topics.IMU, topics.JOINT_STATES, topics.GNSS, topics.CLOCK)
#: ... and a publisher of each of these (the answers; the supervisor's status where one runs)
ANSWERS = (topics.STATE, topics.STEER_RATE_CMD, topics.TRACKING_CMD)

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


def missing_peers(readers, writers, count_subscribers, count_publishers) -> list[str]:
    """What the stepper's tick 0 still waits for: a reader of each sample topic in
    ``readers`` and a publisher of each answer topic in ``writers`` (``count_subscribers`` and
    ``count_publishers`` are the node's own, rclpy's ``Node.count_*``)."""
    waits = [f"a reader of {t}" for t in readers if count_subscribers(t) == 0]
    return waits + [f"a publisher of {t}" for t in writers if count_publishers(t) == 0]


def start_reply(started: bool, missing: list[str], not_ready: str = "") -> tuple[bool, str]:
    """The ``~/lockstep_start`` answer ``(success, message)``: a repeated call (its first
    answer lost) succeeds as the first did; ``not_ready`` (non-empty) refuses with that
    reason before the graph is looked at. ``(True, "tick 0")``: start now."""
    if started:
        return True, "already started"
    if not_ready:
        return False, not_ready
    if missing:
        return False, "waiting for " + ", ".join(missing)
    return True, "tick 0"


def dropped_nodes(text: str) -> frozenset[str]:
    """The node names of a ``/bike/lockstep/dropped`` notice (``std_msgs/String``: names
    separated by commas, as the plant writes them; blanks and empty items ignored)."""
    return frozenset(n.strip() for n in str(text).split(",") if n.strip())

#: the nodes a lockstep ride can go on without (:meth:`Lockstep.drop`)
DROPPABLE = ("mpc_node", "supervisor", "recorder", "estimator_node")

#: what is waited for -> (topic, the node that publishes it)
SILENT = {"command": ("/bike/cmd/steer_rate", "balance_node"),
          "state": ("/bike/state", "estimator_node"),
          "mpc_status": ("/bike/mpc/status", "mpc_node"),
          "tracking": ("/bike/tracking_cmd", "mpc_node"),
          "supervisor": ("/bike/supervisor/status", "supervisor")}


class Lockstep:
    """The answers of one tick at a time (see the module docstring).

    ``wait_for(stamp, by_command, mpc)`` starts the wait; ``on_command``, ``on_state``,
    ``on_mpc_status`` and ``on_tracking`` return True once the tick is fully answered (once
    per tick)."""

    def __init__(self, timeout_s: float):
        if not (math.isfinite(timeout_s) and timeout_s > 0):
            raise ValueError(f"lockstep timeout must be > 0 s, got {timeout_s!r}")
        self.timeout_s = float(timeout_s)
        self.stamp_ns: int | None = None
        self.by_command = False
        self.since: float | None = None
        self.ticks = 0          # ticks answered
        self.late = 0           # answers of no tick waited for
        self.unanswered = 0     # ticks without an IMU sample: nothing answers them
        self.max_wait_s = 0.0
        self._need_mpc = False
        self._answered = False
        self._status: bool | None = None   # None: no MPC status; else "it commanded"
        self._tracking = False
        self._early_tracking: set[int] = set()
        self._need_sup = False
        self._sup = False
        self._early_sup: set[int] = set()
        self.dropped: frozenset[str] = frozenset()

    def drop(self, names) -> None:
        """Wait no more for what only these nodes send (each one of :data:`DROPPABLE`)."""
        names = frozenset(names)
        bad = sorted(names - set(DROPPABLE))
        if bad:
            raise ValueError(f"lockstep cannot go on without {', '.join(bad)} (it can "
                             f"without {', '.join(DROPPABLE)})")
        self.dropped = self.dropped | names

    def wait_for(self, stamp_ns: int, by_command: bool, wall: float, mpc: bool = False,
                 supervisor: bool = False) -> None:
        no_state = "estimator_node" in self.dropped
        self.stamp_ns, self.since = int(stamp_ns), wall
        self.by_command = bool(by_command) or no_state
        self._need_mpc = bool(mpc) and "mpc_node" not in self.dropped and not no_state
        self._need_sup = bool(supervisor) and "supervisor" not in self.dropped
        self._sup = self.stamp_ns in self._early_sup
        self._early_sup.clear()
        self._answered = False
        self._status = None
        self._tracking = self.stamp_ns in self._early_tracking
        self._early_tracking.clear()

    def unanswerable(self) -> None:
        """The tick waited for has no IMU sample: no answer comes; stop waiting for it."""
        if self.stamp_ns is not None:
            self.stamp_ns = None
            self.unanswered += 1

    def _complete(self) -> bool:
        if self.stamp_ns is None or not self._answered:
            return False
        if self._need_mpc and (self._status is None or (self._status and not self._tracking)):
            return False
        if self._need_sup and not self._sup:
            return False
        self.stamp_ns = None
        self.ticks += 1
        return True

    def on_command(self, state_stamp_ns: int) -> bool:
        if self.stamp_ns is None:
            self.late += 1
            return False
        if state_stamp_ns == self.stamp_ns or (state_stamp_ns == 0 and self.by_command):
            self._answered = True
            return self._complete()
        self.late += 1
        return False

    def on_state(self, stamp_ns: int) -> bool:
        if self.stamp_ns is None or self.by_command or stamp_ns != self.stamp_ns:
            return False
        self._answered = True
        return self._complete()

    def on_mpc_status(self, stamp_ns: int, commanded: bool) -> bool:
        if self.stamp_ns is None or stamp_ns != self.stamp_ns:
            return False
        self._status = bool(commanded)
        return self._complete()

    def on_tracking(self, state_stamp_ns: int) -> bool:
        if self.stamp_ns is None:
            self._early_tracking.add(state_stamp_ns)   # ahead of its tick's publish
            return False
        if state_stamp_ns != self.stamp_ns:
            return False
        self._tracking = True
        return self._complete()

    def on_supervisor(self, stamp_ns: int) -> bool:
        if self.stamp_ns is None:
            self._early_sup.add(stamp_ns)
            return False
        if stamp_ns != self.stamp_ns:
            return False
        self._sup = True
        return self._complete()

    def missing(self) -> str:
        """What the tick still waits for (a key of :data:`SILENT`)."""
        if self._need_mpc and self._status is None:
            return "mpc_status"
        if self._need_mpc and self._status and not self._tracking:
            return "tracking"
        if self._need_sup and not self._sup and self._answered:
            return "supervisor"
        return "command" if self.by_command else "state"

    def overdue(self, wall: float) -> str | None:
        """None, or the one-line reason once the answer is later than the timeout."""
        if self.stamp_ns is None or self.since is None:
            return None
        waited = wall - self.since
        self.max_wait_s = max(self.max_wait_s, waited)
        if waited <= self.timeout_s:
            return None
        topic, node = SILENT[self.missing()]
        return (f"no {topic} answering the tick stamped {self.stamp_ns * 1e-9:.3f} s within "
                f"{self.timeout_s:g} s: {node} is silent")
