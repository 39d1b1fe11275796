"""The CAN bridge's side of a lockstep ride (``bike run --plant can --lockstep``; no rclpy).

The virtual ECU in lockstep (:class:`bike_can_bridge.ecu.VirtualEcu`, ``lockstep``) sends the
frames of tick ``n`` (its sensor samples and status), then ``SIM_TICK n``, and waits. The
bridge holds the tick's samples as they come (:meth:`LockstepLink.add`); on ``SIM_TICK`` it
publishes /clock at the tick's stamp (``T0_NS + n * TICK_NS``, as the sim plant node's
lockstep /clock), then the samples in the sim plant's order (joint states, IMU, GNSS), all
stamped with the tick's stamp, and waits for the tick's answers exactly as the sim plant node
does (:class:`bike_common.lockstep.Lockstep`: balance's command of that stamp, the MPC and the
supervisor on their grids). The steer command goes out as ``STEER_CMD`` on its arrival; once
the tick is answered the bridge's safety step runs at the tick's plant time (drive command,
heartbeat, watchdogs: every age is plant time) and ``SIM_STEP n + 1`` lets the ECU integrate
the next tick with the commands it then holds.

A tick whose IMU frames did not arrive (an IMU dropout, a bus-off) has no state, so nothing
answers it: the bridge steps on at once, as the sim plant does. A tick unanswered for
``RESEND_S`` of wall time has its /clock and samples published again (the sensor QoS is best
effort); unanswered for the timeout, :meth:`LockstepLink.overdue` names the silent node.
``END_S`` of plant time after the MPC's goal or a fall the bridge steps no more (the ride's
end, as the sim plant stands still there).
"""

from __future__ import annotations

from bike_common.lockstep import Lockstep, on_mpc_grid, on_supervisor_grid

__all__ = ["END_S", "LockstepLink", "RESEND_S", "STATUS_PERIOD_NS", "T0_NS", "TICK_NS"]

#: /clock of tick 0 [ns] (as the sim plant node's lockstep: every stamp > 0)
T0_NS = 1_000_000_000
#: one tick [ns]: the sensors' 100 Hz (the ECU's ``LOCKSTEP_TICK_S``)
TICK_NS = 10_000_000
#: the bridge's PlantStatus on every 10th tick (its 10 Hz on plant time)
STATUS_PERIOD_NS = 100_000_000
#: a tick unanswered this long (wall) has its samples published again [s]
RESEND_S = 1.0
#: the bridge steps no more this long (plant time) after the MPC's goal or a fall [s]
END_S = 2.0

#: the order a tick's samples are published in (the sim plant node's)
ORDER = ("joints", "imu", "gnss")


class LockstepLink:
    """See the module docstring.

    Parameters
    ----------
    timeout_s : float
        Wall time an answer may take (:class:`bike_common.lockstep.Lockstep`).
    supervisor : bool
        A supervisor is in the graph: its statuses answer from tick 0 on (else from its
        first status on, :meth:`supervisor_seen`).
    """

    def __init__(self, timeout_s: float, supervisor: bool = False):
        self.waits = Lockstep(timeout_s)
        self.supervisor = bool(supervisor)
        self.tick: int | None = None       #: the tick published last (None: not started)
        self.current: list[tuple[str, object]] = []   #: its samples (resent if unanswered)
        self._pending: dict[str, object] = {}
        self.resent_at = 0.0
        self.resent = 0
        self.out_of_order = 0              #: SIM_TICK frames of no expected tick
        self.end_at_ns: int | None = None
        self.ended = False

    # ------------------------------------------------------------------ time
    def stamp_ns(self, tick: int | None = None) -> int:
        """The stamp of ``tick`` (default: the current one) [ns]."""
        tick = self.tick if tick is None else tick
        return T0_NS + (0 if tick is None else int(tick)) * TICK_NS

    def plant_time(self) -> float:
        """Plant time of the current tick [s] (0 before tick 0)."""
        return 0.0 if self.tick is None else self.tick * TICK_NS * 1e-9

    def status_due(self) -> bool:
        """The bridge's PlantStatus goes with this tick (every 10th)."""
        return (self.stamp_ns() - T0_NS) % STATUS_PERIOD_NS == 0

    # ------------------------------------------------------------------ ticks
    def add(self, kind: str, sample) -> None:
        """A decoded sample of the tick being received (``joints``, ``imu``, ``gnss``)."""
        self._pending[kind] = sample

    def on_tick(self, tick: int, released: bool, wall: float) -> tuple[list, bool] | None:
        """``SIM_TICK tick``: the samples to publish (in :data:`ORDER`) and whether the tick
        waits for answers (False: no IMU sample, step on at once). ``released``: a first
        enabled steer command has gone out (from then on balance's command answers, before
        it the estimator's state). None for a tick out of order (counted, nothing done)."""
        expected = 0 if self.tick is None else self.tick + 1
        if int(tick) != expected:
            self.out_of_order += 1
            return None
        self.tick = int(tick)
        self.current = [(k, self._pending[k]) for k in ORDER if k in self._pending]
        self._pending.clear()
        self.resent_at = wall
        ns = self.stamp_ns()
        self.waits.wait_for(ns, by_command=released, wall=wall, mpc=on_mpc_grid(ns),
                            supervisor=self.supervisor and on_supervisor_grid(ns))
        if any(k == "imu" for k, _ in self.current):
            return self.current, True
        self.waits.unanswerable()
        return self.current, False

    def supervisor_seen(self) -> None:
        """A first supervisor status: its statuses answer from the next tick on."""
        self.supervisor = True

    def end(self) -> None:
        """The MPC's goal or a fall: the bridge steps :data:`END_S` more of plant time."""
        if self.end_at_ns is None:
            self.end_at_ns = self.stamp_ns() + int(END_S * 1e9)

    def next_tick(self) -> int | None:
        """The tick to let the ECU integrate up to, or None at the ride's end."""
        if self.end_at_ns is not None and self.stamp_ns() >= self.end_at_ns:
            self.ended = True
            return None
        return 0 if self.tick is None else self.tick + 1

    def resend_due(self, wall: float) -> bool:
        """The current tick is unanswered for :data:`RESEND_S`: publish its samples again."""
        if self.waits.stamp_ns is None or not self.current or wall - self.resent_at <= RESEND_S:
            return False
        self.resent_at = wall
        self.resent += 1
        return True

    def overdue(self, wall: float) -> str | None:
        """None, or the one-line reason naming the silent node (the answer timeout)."""
        return self.waits.overdue(wall)

    def summary(self) -> dict:
        w = self.waits
        return {"ticks": w.ticks, "last_tick": self.tick, "late": w.late,
                "unanswered": w.unanswered, "resent": self.resent,
                "out_of_order": self.out_of_order, "max_wait_s": round(w.max_wait_s, 3),
                "ended": self.ended}
