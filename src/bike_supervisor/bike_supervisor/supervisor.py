"""The safety supervisor's decision core (no rclpy; docs/safety.md has the transition table).

:class:`Supervisor` is fed what the node receives (``on_imu``, ``on_state``, ``on_mpc_status``,
...) with a monotonic time ``now`` [s] of the caller's choosing (the node passes
``time.monotonic()``, tests an injected clock), and :meth:`Supervisor.tick` (20 Hz) evaluates
the inputs into reasons and the reasons into a mode:

* ``fatal`` reasons (a fall, an operator e-stop) -> ESTOP, latched until
  :meth:`Supervisor.release_estop` (an explicit operator action);
* ``stop`` reasons (state, IMU, encoders, balance or MPC lost, lean estimate uncertain,
  DEGRADED for too long, start-up not finished in time, goal reached) -> STOPPING, then
  STOPPED once the bike is slower than ``stopped_speed`` (without a fresh state: once the
  speed limit has reached 0);
* ``stop`` also: balance on its IMU fallback for ``fallback_max_s``, the plant's (or the CAN
  bridge's) status lost, the speed above ``overspeed_factor`` x ``max_speed`` for
  ``overspeed_hold_s``;
* ``degrade`` reasons (GNSS lost, MPC in its safe stop, position estimate uncertain, a
  sensor rate too low, a node's diagnostics at ERROR, the bike more than
  ``max_cross_track_m`` off the path, a node's diagnostics silent for ``diag_timeout_s``)
  -> DEGRADED, back to TRACKING once none has been present for ``recover_hold_s``;
* ``advisory`` reasons (the MPC's status ``mpc_late_cycles`` periods overdue, the recorder
  at ERROR, a consumer that refused non-finite inputs in the last ``refusal_hold_s``:
  ``<consumer>_refusing``, from the running counts in the statuses of balance, the MPC and
  the plant) are reported in the status and change no mode: a late MPC leaves balance on
  the lean setpoint it holds until ``mpc_lost``, a lost recording does not make the bike
  less safe, and the consumers ride out refused values on their own fallbacks, which a
  DEGRADED slow-down made worse (docs/safety.md, "Modes and transitions"). Each onset is
  kept in ``advisory_history``;
* STARTUP -> TRACKING once every input is present, no reason is active and the estimate has
  converged (position and lean std below the ``converge_*`` bounds) for ``converge_hold_s``;
  with ``require_arm`` also only once the operator has armed (:meth:`Supervisor.arm`; the
  reason ``waiting_for_arm`` until then). An arm counts (``arm_seq``, in every status: the
  consumers' latched stops end only at an arm made after them, bike_common.command_gate);
  from STOPPED it starts a new ride (STARTUP); a stop mode disarms.

The command gate's limits (published in the status, applied by the consumers with
:class:`bike_common.command_gate.CommandGate`) follow the mode: the lean-setpoint limit moves
to the mode's target at ``lean_limit_rate`` (so the MPC's first commands after STARTUP are
bounded by a ramp from 0; for ``soft_start_s`` after the first TRACKING only at
``soft_start_lean_rate``), the speed limit falls from the bike's speed to the mode's target at
``decel_*`` (DEGRADED: ``degraded_speed``; STOPPING: 0), is 0 at once in STOPPED and ESTOP, and
jumps back to "no limit" in TRACKING.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from bike_common.command_gate import (
    DEGRADED,
    ESTOP,
    MODE_NAMES,
    STARTUP,
    STOPPED,
    STOPPING,
    TRACKING,
)

__all__ = ["INPUTS", "Supervisor", "SupervisorConfig", "SupervisorError", "Snapshot"]

#: The inputs watched for freshness: name -> what loses it means.
INPUTS = ("imu", "joints", "gnss", "state", "mpc", "balance", "plant")
#: MpcStatus codes (bike_msgs/MpcStatus).
MPC_SOLVED, MPC_FALLBACK, MPC_SAFE_STOP, MPC_GOAL, MPC_NO_PATH, MPC_NO_STATE, MPC_STANDBY = \
    range(7)
#: BalanceStatus codes (bike_msgs/BalanceStatus).
BAL_OK, BAL_NO_TRACKING, BAL_ERROR, BAL_FALLBACK = range(4)


class SupervisorError(ValueError):
    """A configuration value was refused."""


@dataclass(frozen=True)
class SupervisorConfig:
    """Thresholds of the supervisor (SI units; parameters of ``supervisor``)."""

    #: an input is lost when its newest message is older than this [s]. These decide that
    #: the ride is over; the fast reactions are the consumers' own (balance's IMU fallback
    #: after 100 ms, the bridge's steer watchdog 50 ms, the drive's speed timeout 300 ms).
    #: Measured on the CAN path: state gaps of 150-290 ms in a ride's first seconds.
    timeouts: dict = field(default_factory=lambda: {
        "imu": 0.5, "joints": 0.5, "gnss": 0.5, "state": 0.5, "mpc": 0.5,
        "balance": 0.5, "plant": 0.5})
    #: nominal rates [Hz]; a rate below ``min_rate_fraction`` of it over ``rate_window_s`` is
    #: a degrade reason
    rates_hz: dict = field(default_factory=lambda: {
        "imu": 100.0, "joints": 100.0, "gnss": 10.0, "state": 100.0})
    min_rate_fraction: float = 0.5
    rate_window_s: float = 1.0
    #: estimate: 1-sigma bounds [m], [rad]
    converge_pos_std: float = 0.5
    converge_lean_std: float = math.radians(2.0)
    converge_hold_s: float = 0.5
    degraded_pos_std: float = 2.0
    stop_lean_std: float = math.radians(5.0)
    #: time limits [s]
    recover_hold_s: float = 1.0
    degraded_max_s: float = 15.0
    startup_timeout_s: float = 60.0
    #: in STARTUP a stop reason must hold this long before STOPPING [s]: the MPC does not act
    #: yet and balance rides out a host stall on its fallback (a 290 ms state gap at start-up
    #: on the CAN path was measured); a node that is gone stays gone
    startup_stop_hold_s: float = 1.0
    #: gate profile
    max_lean: float = math.pi / 6
    degraded_lean: float = math.radians(10.0)
    lean_limit_rate: float = math.radians(10.0)
    #: soft start: for ``soft_start_s`` after the first entry into TRACKING the lean limit
    #: rises at only ``soft_start_lean_rate`` (the MPC gets its authority gradually; issue
    #: 16's start goal: |lean setpoint| <= 2 deg in the first 3 s)
    soft_start_s: float = 4.0
    soft_start_lean_rate: float = math.radians(0.75)
    degraded_speed: float = 3.0
    decel_degraded: float = 0.5
    decel_stopping: float = 1.0
    stopped_speed: float = 0.3
    #: nodes whose /diagnostics at ERROR is a degrade reason ("" = none)
    diag_nodes: tuple = ("estimator_node", "mpc_node", "can_bridge_node")
    #: ... of those, the ones whose ERROR is a stop reason: the bridge at ERROR is in
    #: SAFE_STOP (it has disabled the steer and stopped the drive), the ride is over
    diag_stop_nodes: tuple = ("can_bridge_node",)
    #: ... once their ERROR has held this long [s] (seen by the ticks). The bridge's own steer
    #: watchdog SAFE_STOP clears at the next command: a 50-100 ms gap of the balance commands
    #: on a loaded host gives an ERROR of 10-50 ms that the bridge has already answered (it
    #: stopped the drive, and runs again on the next command). Since its SAFE_STOP events reach
    #: /diagnostics at once, such a trip ended CAN rides in STOPPING 2 s in (2 of 4 fault
    #: rides); a bus-off or a lost driver holds its ERROR and still stops the ride.
    diag_stop_hold_s: float = 0.1
    #: balance on its IMU fallback (BalanceStatus FALLBACK) this long: a stop reason [s]
    fallback_max_s: float = 0.5
    #: |cross-track error| of the MPC's status above this: a degrade reason [m]
    max_cross_track_m: float = 2.0
    #: the bike's speed above ``overspeed_factor`` x ``max_speed`` for ``overspeed_hold_s``:
    #: a stop reason (``max_speed`` inf: no check)
    max_speed: float = math.inf
    overspeed_factor: float = 1.1
    overspeed_hold_s: float = 0.5
    #: the MPC's status this many of its periods overdue: an advisory reason
    mpc_period_s: float = 0.1
    mpc_late_cycles: float = 2.0
    #: a node of ``diag_nodes`` whose /diagnostics (1 Hz) stop this long: a degrade reason,
    #: and its last level no longer counts [s]
    diag_timeout_s: float = 5.0
    #: nodes whose /diagnostics at ERROR is an advisory reason
    advisory_diag_nodes: tuple = ("recorder",)
    #: STARTUP -> TRACKING needs the operator's arm (:meth:`Supervisor.arm`)
    require_arm: bool = False
    #: a consumer's count of refused inputs rose in the last this many seconds: the advisory
    #: reason ``<consumer>_refusing`` [s]
    refusal_hold_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("min_rate_fraction", "rate_window_s", "converge_pos_std",
                     "converge_lean_std", "degraded_pos_std", "stop_lean_std", "recover_hold_s",
                     "degraded_max_s", "startup_timeout_s", "lean_limit_rate", "decel_degraded",
                     "decel_stopping", "soft_start_lean_rate", "startup_stop_hold_s",
                     "diag_stop_hold_s", "fallback_max_s", "max_cross_track_m", "max_speed",
                     "overspeed_factor", "overspeed_hold_s", "mpc_period_s", "mpc_late_cycles",
                     "diag_timeout_s", "refusal_hold_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0
                    and (math.isfinite(v) or name == "max_speed")):
                raise SupervisorError(f"{name} must be finite and > 0, got {v!r}")
        for name in ("converge_hold_s", "max_lean", "degraded_lean", "degraded_speed",
                     "stopped_speed", "soft_start_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise SupervisorError(f"{name} must be finite and >= 0, got {v!r}")
        if set(self.timeouts) != set(INPUTS):
            raise SupervisorError(f"timeouts must name exactly {INPUTS}")
        for k, v in self.timeouts.items():
            if not (math.isfinite(v) and v > 0):
                raise SupervisorError(f"timeout of {k} must be finite and > 0, got {v!r}")
        if self.degraded_lean > self.max_lean:
            raise SupervisorError("degraded_lean must be <= max_lean")
        if self.converge_pos_std > self.degraded_pos_std:
            raise SupervisorError("converge_pos_std must be <= degraded_pos_std")


@dataclass
class Snapshot:
    """What the status message carries after one :meth:`Supervisor.tick`."""

    mode: int
    mode_name: str
    reasons: tuple
    speed_limit: float
    lean_limit: float
    time_in_mode: float
    transitions: int
    degraded_entries: int
    inputs_stale: int
    rejected_inputs: int
    arm_seq: int = 0


class _Input:
    __slots__ = ("last", "seen", "stamps", "lost")

    def __init__(self):
        self.last: float | None = None
        self.seen = False
        self.stamps: deque = deque()
        self.lost = False


class Supervisor:
    """See the module docstring. ``now`` is the monotonic time of the first tick's clock."""

    def __init__(self, config: SupervisorConfig | None = None, now: float = 0.0):
        self.cfg = config if config is not None else SupervisorConfig()
        self.t0 = float(now)
        self.inputs = {k: _Input() for k in INPUTS}
        self.mode = STARTUP
        self.t_mode = float(now)
        self.t_last_tick: float | None = None
        self.reasons: tuple = ("waiting_for_inputs",)
        self.transitions = 0
        self.degraded_entries = 0
        self.inputs_stale = 0
        self.rejected_inputs = 0
        self.history: list[tuple[float, str, str]] = [(float(now), "STARTUP", "start")]
        # newest input values
        self.state_valid = False
        self.state_fallen = False
        self.v = 0.0
        self.pos_std = math.inf
        self.lean_std = math.inf
        self.mpc_status: int | None = None
        self.balance_state: int | None = None
        self.plant_fallen = False
        self.gnss_fix = True
        self.diag_errors: dict[str, bool] = {}
        self._diag_seen: dict[str, float] = {}   # node -> time of its newest diagnostics
        self._diag_error_since: dict[str, float] = {}
        self.cross_track = math.nan
        self._fallback_since: float | None = None
        self._overspeed_since: float | None = None
        self.advisory: list[str] = []
        self.estop_requested = False
        self._converged_since: float | None = None
        self._startup_stop_since: float | None = None
        self._clear_since: float | None = None
        self.speed_limit = math.inf
        self.lean_limit = 0.0
        self.t_first_tracking: float | None = None
        self.armed = False
        self.arm_seq = 0
        #: consumer -> (its newest count of refused inputs, the time it last rose or None)
        self._refusals: dict[str, tuple[int, float | None]] = {}
        #: ``(time, reason)`` of each advisory reason's onset (the first 1000)
        self.advisory_history: list[tuple[float, str]] = []
        self._advisory_prev: set[str] = set()

    # ------------------------------------------------------------------ inputs
    def _arrive(self, name: str, now: float) -> None:
        inp = self.inputs[name]
        inp.last = now
        inp.seen = True
        if name in self.cfg.rates_hz:
            inp.stamps.append(now)
            while inp.stamps and now - inp.stamps[0] > self.cfg.rate_window_s:
                inp.stamps.popleft()

    def on_imu(self, now: float) -> None:
        self._arrive("imu", now)

    def on_joints(self, now: float) -> None:
        self._arrive("joints", now)

    def on_gnss(self, now: float, fix: bool = True) -> None:
        """A GNSS message; ``fix`` False (NavSatFix STATUS_NO_FIX) counts as no GNSS."""
        if fix:
            self._arrive("gnss", now)

    def on_state(self, now: float, valid: bool, v: float, pos_std: float, lean_std: float,
                 fallen: bool = False) -> bool:
        """A /bike/state. Non-finite speed or std is refused (counted); the message still
        proves the estimator alive only when it is valid."""
        if not all(math.isfinite(x) or (x == math.inf) for x in (pos_std, lean_std)) \
                or not math.isfinite(v):
            self.rejected_inputs += 1
            return False
        self.state_valid = bool(valid)
        self.state_fallen = bool(fallen) and bool(valid)
        if valid:
            self._arrive("state", now)
            self.v = float(v)
            self.pos_std = float(pos_std)
            self.lean_std = float(lean_std)
        return True

    def on_mpc_status(self, now: float, status: int, cross_track: float = math.nan) -> None:
        """An MpcStatus: its code and its cross-track error [m] (NaN: none this cycle)."""
        if int(status) not in range(7):
            self.rejected_inputs += 1
            return
        self._arrive("mpc", now)
        self.mpc_status = int(status)
        self.cross_track = float(cross_track)

    def on_balance_status(self, now: float, state: int) -> None:
        if int(state) not in range(4):
            self.rejected_inputs += 1
            return
        self._arrive("balance", now)
        self.balance_state = int(state)
        if self.balance_state != BAL_FALLBACK:
            self._fallback_since = None
        elif self._fallback_since is None:
            self._fallback_since = now

    def on_plant_status(self, now: float, fallen: bool) -> None:
        self._arrive("plant", now)
        self.plant_fallen = self.plant_fallen or bool(fallen)

    #: the consumers whose statuses count refused inputs
    REFUSERS = ("balance", "mpc", "plant")

    def on_refusals(self, now: float, consumer: str, total: int) -> None:
        """``consumer``'s running count of refused inputs (BalanceStatus ``rejected_nan``,
        MpcStatus ``rejected_states``, PlantStatus ``commands_rejected``). The first count
        is the baseline (a restarted consumer's lower count is a new one); a rise is a
        refusal at ``now``."""
        if consumer not in self.REFUSERS:
            raise SupervisorError(f"unknown consumer {consumer!r} (one of {self.REFUSERS})")
        total = int(total)
        last = self._refusals.get(consumer)
        if last is None or total < last[0]:
            self._refusals[consumer] = (total, None if last is None else last[1])
        elif total > last[0]:
            self._refusals[consumer] = (total, now)

    def on_diagnostic(self, name: str, level: int, now: float | None = None) -> None:
        """One DiagnosticStatus (``name``: the node's name, e.g. its hardware_id) at ``now``
        (None: its age is not watched); only nodes of ``diag_nodes`` and
        ``advisory_diag_nodes`` count."""
        if name in self.cfg.diag_nodes or name in self.cfg.advisory_diag_nodes:
            self.diag_errors[name] = int(level) >= 2
            if now is not None:
                self._diag_seen[name] = now

    def request_estop(self) -> None:
        """An operator (or a fault detector) asks for the e-stop: ESTOP at the next tick."""
        self.estop_requested = True

    def release_estop(self) -> bool:
        """The explicit operator action that leaves ESTOP (to STOPPED: the ride is over, a new
        ride needs a new start). False when not in ESTOP or while a fatal reason holds."""
        if self.mode != ESTOP:
            return False
        self.estop_requested = False
        if self._fatal():
            return False
        self._enter(STOPPED, "operator_release", self.t_last_tick or self.t0)
        return True

    def arm(self, now: float) -> tuple[bool, str]:
        """The operator's arm: in STARTUP it lets the ride start (TRACKING once ready); in
        STOPPED it starts a new ride (STARTUP, its time-out from now). Refused while riding
        (already armed), stopping, or in ESTOP (release it first). (ok, what happened)."""
        m = self.mode
        if m == STARTUP:
            already = self.armed
            self.armed = True
            if not already:
                self.arm_seq += 1
            return True, "armed" + (" already" if already else "") + ": TRACKING once ready"
        if m == STOPPED:
            self.armed = True
            self.arm_seq += 1
            self.t0 = float(now)   # the start-up time-out of the new ride
            self._converged_since = None
            self._startup_stop_since = None
            self._enter(STARTUP, "armed", now)
            return True, "armed: a new ride (STARTUP)"
        why = {ESTOP: "in ESTOP: release it first", STOPPING: "still STOPPING"}.get(
            m, f"already armed ({MODE_NAMES[m]})")
        return False, f"not armed: {why}"

    # ------------------------------------------------------------------ evaluation
    def _fresh(self, name: str, now: float) -> bool:
        inp = self.inputs[name]
        return inp.last is not None and now - inp.last <= self.cfg.timeouts[name]

    def _rate_low(self, name: str, now: float) -> bool:
        inp = self.inputs[name]
        nominal = self.cfg.rates_hz.get(name)
        if nominal is None or inp.last is None or not inp.stamps:
            return False
        if now - self.t_first_seen(name) < self.cfg.rate_window_s:
            return False   # not a whole window yet
        while inp.stamps and now - inp.stamps[0] > self.cfg.rate_window_s:
            inp.stamps.popleft()
        return len(inp.stamps) / self.cfg.rate_window_s < self.cfg.min_rate_fraction * nominal

    def t_first_seen(self, name: str) -> float:
        inp = self.inputs[name]
        return inp.stamps[0] if inp.stamps else (inp.last or 0.0)

    def _fatal(self) -> list[str]:
        r = []
        if self.plant_fallen or self.state_fallen:
            r.append("fallen")
        if self.estop_requested:
            r.append("operator_estop")
        return r

    def evaluate(self, now: float) -> tuple[list[str], list[str], list[str]]:
        """(fatal, stop, degrade) reasons at ``now``."""
        c = self.cfg
        stop, degrade = [], []
        fresh = {k: self._fresh(k, now) for k in INPUTS}
        for k in INPUTS:
            inp = self.inputs[k]
            lost = inp.seen and not fresh[k]
            if lost and not inp.lost:
                self.inputs_stale += 1
            inp.lost = lost
        if self.inputs["state"].seen and not fresh["state"]:
            stop.append("state_lost")
        if self.inputs["imu"].seen and not fresh["imu"]:
            stop.append("imu_lost")
        if self.inputs["joints"].seen and not fresh["joints"]:
            stop.append("joints_lost")
        if self.inputs["balance"].seen and not fresh["balance"]:
            stop.append("balance_lost")
        elif fresh["balance"] and self.balance_state == BAL_ERROR:
            stop.append("balance_error")
        if fresh["state"] and self.lean_std > c.stop_lean_std and self.mode != STARTUP:
            stop.append("lean_uncertain")
        if self.mpc_status == MPC_GOAL and fresh["mpc"]:
            stop.append("goal")
        if self.mode == DEGRADED and now - self.t_mode > c.degraded_max_s:
            stop.append("degraded_too_long")
        if self.mode == STARTUP and now - self.t0 > c.startup_timeout_s:
            stop.append("startup_timeout")
        if self.inputs["gnss"].seen and not fresh["gnss"]:
            degrade.append("gnss_lost")
        if self.inputs["mpc"].seen and not fresh["mpc"]:
            stop.append("mpc_lost")   # nothing tracks the path any more: end the ride
        elif fresh["mpc"] and self.mpc_status == MPC_SAFE_STOP:
            degrade.append("mpc_safe_stop")
        elif fresh["mpc"] and self.mpc_status == MPC_NO_STATE and self.mode != STARTUP:
            degrade.append("mpc_no_state")
        if fresh["state"] and self.pos_std > c.degraded_pos_std:
            degrade.append("position_uncertain")
        for k in c.rates_hz:
            if fresh[k] and self._rate_low(k, now):
                degrade.append(f"{k}_rate_low")
        if self.inputs["plant"].seen and not fresh["plant"]:
            stop.append("plant_lost")
        if (self._fallback_since is not None and fresh["balance"]
                and now - self._fallback_since >= c.fallback_max_s - 1e-9):
            stop.append("balance_fallback")
        limit = c.overspeed_factor * c.max_speed
        if fresh["state"] and self.mode in (TRACKING, DEGRADED) and self.v > limit:
            if self._overspeed_since is None:
                self._overspeed_since = now
            if now - self._overspeed_since >= c.overspeed_hold_s - 1e-9:
                stop.append("overspeed")
        else:
            self._overspeed_since = None
        if fresh["mpc"] and abs(self.cross_track) > c.max_cross_track_m:
            degrade.append("off_path")
        self.advisory = []
        for consumer, (_n, rose) in sorted(self._refusals.items()):
            if rose is not None and now - rose < c.refusal_hold_s:
                self.advisory.append(f"{consumer}_refusing")
        mpc = self.inputs["mpc"]
        if (fresh["mpc"] and self.mode != STARTUP
                and now - mpc.last > (1.0 + c.mpc_late_cycles) * c.mpc_period_s + 1e-9):
            self.advisory.append("mpc_late")
        for name, err in sorted(self.diag_errors.items()):
            seen = self._diag_seen.get(name)
            if seen is not None and now - seen > c.diag_timeout_s:
                self._diag_error_since.pop(name, None)
                (self.advisory if name in c.advisory_diag_nodes else degrade).append(
                    f"{name}_diagnostics_stale")
            elif not err:
                self._diag_error_since.pop(name, None)
            elif name in c.advisory_diag_nodes:
                self.advisory.append(f"{name}_error")
            elif name not in c.diag_stop_nodes:
                degrade.append(f"{name}_error")
            elif now - self._diag_error_since.setdefault(name, now) >= c.diag_stop_hold_s - 1e-9:
                stop.append(f"{name}_error")
        for r in self.advisory:
            if r not in self._advisory_prev and len(self.advisory_history) < 1000:
                self.advisory_history.append((now, r))
        self._advisory_prev = set(self.advisory)
        return self._fatal(), stop, degrade

    def _ready(self, now: float) -> bool:
        """STARTUP -> TRACKING: every input fresh and the estimate converged."""
        c = self.cfg
        need = ("imu", "joints", "gnss", "state", "mpc", "balance")
        return (all(self._fresh(k, now) for k in need) and self.state_valid
                and self.pos_std <= c.converge_pos_std and self.lean_std <= c.converge_lean_std)

    def _enter(self, mode: int, reason: str, now: float) -> None:
        if mode == self.mode:
            return
        if mode in (STOPPING, DEGRADED):
            # the deceleration starts from the bike's speed, not from "no limit"
            self.speed_limit = min(self.speed_limit, max(self.v, 0.0))
        if mode == DEGRADED:
            self.degraded_entries += 1
        if mode == TRACKING and self.t_first_tracking is None:
            self.t_first_tracking = now
        if mode in (STOPPING, STOPPED, ESTOP):
            self.armed = False   # a new ride needs a new arm
        self.mode = mode
        self.t_mode = now
        self.transitions += 1
        self._clear_since = None
        self.history.append((now, MODE_NAMES[mode], reason))

    def tick(self, now: float) -> Snapshot:
        """Evaluate and move the mode and the gate limits to ``now``."""
        dt = 0.0 if self.t_last_tick is None else max(0.0, now - self.t_last_tick)
        self.t_last_tick = now
        fatal, stop, degrade = self.evaluate(now)
        m = self.mode
        if fatal and m != ESTOP:
            self._enter(ESTOP, fatal[0], now)
        elif m == STARTUP:
            started = all(self.inputs[k].seen for k in ("imu", "joints", "state", "balance"))
            if stop and started and self._startup_stop_since is None:
                self._startup_stop_since = now
            elif not stop:
                self._startup_stop_since = None
            if "startup_timeout" in stop or (
                    stop and self._startup_stop_since is not None
                    and now - self._startup_stop_since >= self.cfg.startup_stop_hold_s):
                self._enter(STOPPING, stop[0], now)
            elif not stop and not degrade and self._ready(now):
                if self._converged_since is None:
                    self._converged_since = now
                if (now - self._converged_since >= self.cfg.converge_hold_s
                        and (self.armed or not self.cfg.require_arm)):
                    self._enter(TRACKING, "converged", now)
            else:
                self._converged_since = None
        elif m == TRACKING:
            if stop:
                self._enter(STOPPING, stop[0], now)
            elif degrade:
                self._enter(DEGRADED, degrade[0], now)
        elif m == DEGRADED:
            if stop:
                self._enter(STOPPING, stop[0], now)
            elif degrade:
                self._clear_since = None
            else:
                if self._clear_since is None:
                    self._clear_since = now
                if now - self._clear_since >= self.cfg.recover_hold_s:
                    self._enter(TRACKING, "recovered", now)
        elif m == STOPPING:
            # the bike is known to be slow, or (no state) the speed limit has reached 0
            if self._fresh("state", now):
                if self.v <= self.cfg.stopped_speed:
                    self._enter(STOPPED, "stopped", now)
            elif self.speed_limit <= 0.0:
                self._enter(STOPPED, "stopped", now)
        if self.mode == STARTUP:
            waiting = ("waiting_for_inputs",)
            if self.inputs["state"].seen:
                waiting = (("waiting_for_arm",) if self._converged_since is not None
                           and self.cfg.require_arm and not self.armed else ("converging",))
            self.reasons = tuple(stop + degrade + self.advisory) or waiting
        else:
            self.reasons = tuple(fatal + stop + degrade + self.advisory)
        self._move_limits(dt, now)
        return self.snapshot(now)

    def _move_limits(self, dt: float, now: float) -> None:
        c = self.cfg
        m = self.mode
        lean_target = {STARTUP: 0.0, TRACKING: c.max_lean, DEGRADED: c.degraded_lean}.get(m, 0.0)
        rate = c.lean_limit_rate
        if (m == TRACKING and self.t_first_tracking is not None
                and now - self.t_first_tracking < c.soft_start_s):
            rate = min(rate, c.soft_start_lean_rate)
        step = rate * dt
        if self.lean_limit < lean_target:
            self.lean_limit = min(lean_target, self.lean_limit + step)
        else:
            self.lean_limit = max(lean_target, self.lean_limit - step)
        if m in (STARTUP, TRACKING):
            self.speed_limit = math.inf
        elif m == DEGRADED:
            # from the bike's speed at entry (_enter) down to degraded_speed, never up
            if self.speed_limit > c.degraded_speed:
                self.speed_limit = max(c.degraded_speed,
                                       self.speed_limit - c.decel_degraded * dt)
        elif m == STOPPING:
            self.speed_limit = max(0.0, self.speed_limit - c.decel_stopping * dt)
        else:  # STOPPED, ESTOP
            self.speed_limit = 0.0
            if m == ESTOP:
                self.lean_limit = 0.0

    def snapshot(self, now: float) -> Snapshot:
        return Snapshot(self.mode, MODE_NAMES[self.mode], self.reasons, self.speed_limit,
                        self.lean_limit, now - self.t_mode, self.transitions,
                        self.degraded_entries, self.inputs_stale, self.rejected_inputs,
                        self.arm_seq)
