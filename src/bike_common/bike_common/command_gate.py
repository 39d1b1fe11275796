"""The consumer side of the supervisor's command gate (no rclpy; docs/safety.md).

The supervisor (``bike_supervisor``) publishes ``/bike/supervisor/status`` at 20 Hz with a mode
and two limits: ``speed_limit`` [m/s] and ``lean_setpoint_limit`` [rad], already ramped (its
deceleration profile). Every actuator-side consumer (the balance controller, the sim plant, the
CAN bridge) applies them with :class:`CommandGate`, and acts as STOPPING on its own when:

* the status has been seen (or ``require_supervisor`` is set) and is missing for
  ``status_timeout_s`` (200 ms): the drive speed ramps to 0 at ``decel_m_s2`` from the last
  speed it applied, and the lean limit ramps to 0 at ``lean_rate_rad_s``;
* a speed command was received and none arrived for ``speed_timeout_s`` (300 ms): the same
  deceleration ramp (the drive never keeps its last speed on its own).

Every age is on the caller's monotonic clock (seconds, injected: ``now`` arguments), never on a
message stamp, so a sim-time or wall-clock step neither trips nor blinds the watchdogs.
Non-finite or negative inputs are refused and counted (``rejected``).

One supervisor, latched stops (docs/safety.md, "Latch and arm"): each status carries the
supervisor's ``session`` (drawn at its start) and ``arm_seq`` (the operator's arms so far).

* The gate follows one session: the first it sees. A status of another session (a second
  publisher, a restarted supervisor, ``bike bag play`` into the live domain) is refused and
  counted (``foreign``), until that session shows an arm made while the gate watched it (its
  ``arm_seq`` higher than when the gate first saw it): the operator armed the new supervisor,
  and the gate follows it from then on.
* A stop mode (STOPPING, STOPPED, ESTOP) latches: until a status shows an arm made after the
  latch (a higher ``arm_seq`` of the session), a status of a milder mode keeps the stop mode
  and can only lower the limits (``unarmed`` counts them). A supervisor never leaves a stop
  mode by itself; so only an operator's arm ends a stop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["MODE_NAMES", "STOP_MODES", "STARTUP", "TRACKING", "DEGRADED", "STOPPING", "STOPPED",
           "ESTOP", "CommandGate", "GateConfig"]

#: Mode numbers, the same as ``bike_msgs/SupervisorStatus`` MODE_*.
STARTUP, TRACKING, DEGRADED, STOPPING, STOPPED, ESTOP = range(6)
MODE_NAMES = ("STARTUP", "TRACKING", "DEGRADED", "STOPPING", "STOPPED", "ESTOP")
#: the modes that latch in the consumers until the operator's arm
STOP_MODES = frozenset((STOPPING, STOPPED, ESTOP))


@dataclass(frozen=True)
class GateConfig:
    """Timeouts and the own stop profile of a consumer (SI units)."""

    status_timeout_s: float = 0.2
    speed_timeout_s: float = 0.3
    decel_m_s2: float = 1.0
    lean_rate_rad_s: float = math.radians(10.0)
    require_supervisor: bool = False

    def __post_init__(self) -> None:
        for name in ("status_timeout_s", "speed_timeout_s", "decel_m_s2", "lean_rate_rad_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")


class CommandGate:
    """See the module docstring.

    Parameters
    ----------
    config : GateConfig
    now : float
        Monotonic time at construction [s] (with ``require_supervisor`` the status counts as
        missing ``status_timeout_s`` after this).
    max_lean : float
        The consumer's own lean-setpoint limit [rad] (used while no supervisor is involved).

    Attributes
    ----------
    reason : str
        ``""`` (following the supervisor or no supervisor involved), ``"supervisor_lost"`` or
        ``"speed_timeout"`` (acting as STOPPING on its own).
    rejected, own_stops : int
        Refused inputs; entries into an own stop.
    foreign, unarmed : int
        Statuses of another supervisor session refused; milder statuses held at a latched stop.
    latched : bool
        A stop mode holds until an arm (see the module docstring).
    """

    def __init__(self, config: GateConfig | None = None, now: float = 0.0,
                 max_lean: float = math.pi / 6):
        self.cfg = config if config is not None else GateConfig()
        self.max_lean = float(max_lean)
        self.t_start = float(now)
        self.mode: int | None = None          # last supervisor mode received
        self.speed_limit = math.inf
        self.lean_limit = self.max_lean
        self.t_status: float | None = None
        self.speed_cmd: float | None = None
        self.t_speed: float | None = None
        self.rejected = 0
        self.own_stops = 0
        self.foreign = 0
        self.unarmed = 0
        self.session: int | None = None       # the supervisor session followed
        self.latched = False
        self._latch_seq = 0                   # that session's arm_seq at the latch
        self._other_seq: dict[int, int] = {}  # other sessions: arm_seq when first seen
        self.reason = ""
        self.last_speed: float | None = None  # last speed handed out
        self.last_lean_limit = self.max_lean
        self._ramp_t0: float | None = None
        self._ramp_v0 = 0.0
        self._ramp_l0 = 0.0

    # ------------------------------------------------------------------ inputs
    def on_status(self, mode: int, speed_limit: float, lean_limit: float, now: float,
                  session: int | None = None, arm_seq: int = 0) -> bool:
        """A supervisor status; False (counted) for an unknown mode or bad limits
        (``rejected``) or another supervisor's (``foreign``: see the module docstring).
        ``session`` None: no session check (a caller without one)."""
        if (int(mode) not in range(6) or math.isnan(speed_limit) or speed_limit < 0.0
                or not math.isfinite(lean_limit) or lean_limit < 0.0):
            self.rejected += 1
            return False
        mode, arm_seq = int(mode), int(arm_seq)
        if session is not None:
            if self.session is None:
                self.session = int(session)
            elif int(session) != self.session:
                first = self._other_seq.setdefault(int(session), arm_seq)
                if arm_seq <= first:
                    self.foreign += 1
                    return False
                # the operator armed this supervisor while the gate watched: follow it
                self.session, self._other_seq = int(session), {}
                self.latched = False
            elif self.latched and arm_seq > self._latch_seq:
                self.latched = False   # the operator's arm after the stop
        limit = min(float(lean_limit), self.max_lean)
        if self.latched and mode not in STOP_MODES:
            self.unarmed += 1   # a stop holds: the limits only go down
            self.speed_limit = min(self.speed_limit, float(speed_limit))
            self.lean_limit = min(self.lean_limit, limit)
            self.t_status = float(now)
            return True
        if mode in STOP_MODES and not self.latched:
            self.latched, self._latch_seq = True, arm_seq
        self.mode = mode
        self.speed_limit = float(speed_limit)
        self.lean_limit = limit
        self.t_status = float(now)
        return True

    def on_speed(self, speed: float, now: float) -> bool:
        """A drive speed command [m/s]; False (counted) if not finite or negative."""
        if not math.isfinite(speed) or speed < 0.0:
            self.rejected += 1
            return False
        self.speed_cmd = float(speed)
        self.t_speed = float(now)
        return True

    # ------------------------------------------------------------------ state
    def supervised(self) -> bool:
        """A supervisor is involved: seen once, or required."""
        return self.t_status is not None or self.cfg.require_supervisor

    def status_lost(self, now: float) -> bool:
        if not self.supervised():
            return False
        t = self.t_status if self.t_status is not None else self.t_start
        return now - t > self.cfg.status_timeout_s

    def speed_lost(self, now: float) -> bool:
        return self.t_speed is not None and now - self.t_speed > self.cfg.speed_timeout_s

    def _own_reason(self, now: float) -> str:
        if self.status_lost(now):
            return "supervisor_lost"
        if self.speed_lost(now):
            return "speed_timeout"
        return ""

    def _update(self, now: float) -> None:
        reason = self._own_reason(now)
        if reason and self._ramp_t0 is None:
            # the ramp starts when the input became overdue (a late check does not delay it)
            if reason == "supervisor_lost":
                t = self.t_status if self.t_status is not None else self.t_start
                onset = t + self.cfg.status_timeout_s
            else:
                onset = self.t_speed + self.cfg.speed_timeout_s
            self._ramp_t0 = min(now, onset)
            self._ramp_v0 = self.last_speed if self.last_speed is not None else (
                self.speed_cmd if self.speed_cmd is not None else 0.0)
            if not math.isfinite(self._ramp_v0):
                self._ramp_v0 = 0.0
            self._ramp_l0 = min(self.last_lean_limit, self.lean_limit if self.t_status
                                is not None else self.max_lean)
            self.own_stops += 1
        elif not reason:
            self._ramp_t0 = None
        self.reason = reason

    def effective_mode(self, now: float) -> int | None:
        """The mode this consumer acts in: STOPPING while on its own stop, else the
        supervisor's (None without a supervisor)."""
        self._update(now)
        return STOPPING if self.reason else self.mode

    # ------------------------------------------------------------------ outputs
    def speed(self, now: float, fallback: float | None = None) -> float | None:
        """The drive speed to apply now [m/s]; None when nothing is to change (no speed
        command yet and no stop: e.g. the launcher holds its speed). ``fallback`` is the
        speed the drive holds before the first command (the launch speed), the start of an
        own ramp then."""
        self._update(now)
        if self.last_speed is None and fallback is not None and math.isfinite(fallback):
            self.last_speed = float(fallback)
        if self._ramp_t0 is not None:
            v = max(0.0, self._ramp_v0 - self.cfg.decel_m_s2 * (now - self._ramp_t0))
            if self.speed_cmd is not None and self.reason != "speed_timeout":
                v = min(v, self.speed_cmd)
        elif self.speed_cmd is not None:
            v = min(self.speed_cmd, self.speed_limit)
        elif self.t_status is not None and math.isfinite(self.speed_limit) \
                and self.last_speed is not None:
            v = min(self.last_speed, self.speed_limit)   # the supervisor slows the launch speed
        else:
            return None
        self.last_speed = v
        return v

    def lean(self, lean_setpoint: float, now: float) -> float:
        """``lean_setpoint`` [rad] clamped to the lean limit in force now."""
        lim = self.lean_limit_now(now)
        return min(max(lean_setpoint, -lim), lim)

    def lean_limit_now(self, now: float) -> float:
        """The lean-setpoint limit in force now [rad] (see the module docstring)."""
        self._update(now)
        if self._ramp_t0 is not None and self.reason == "supervisor_lost":
            lim = max(0.0, self._ramp_l0 - self.cfg.lean_rate_rad_s * (now - self._ramp_t0))
        elif self.t_status is not None:
            lim = self.lean_limit
        else:
            lim = self.max_lean
        self.last_lean_limit = lim
        return lim
