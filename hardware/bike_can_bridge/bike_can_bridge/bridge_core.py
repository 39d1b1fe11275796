"""The CAN bridge without ROS: receive path, sensor assembly, command envelope, watchdog,
e-stop latch and bus-error policy (python-can + cantools only; no rclpy).

:class:`BridgeCore` is a ``can.Listener``. The lifecycle node (``can_bridge_node``) feeds it
ROS commands and publishes the samples it hands to its sinks; tests drive it directly on
python-can's ``virtual`` bus. Three threads touch it, all under one lock:

* the python-can ``Notifier`` thread calls :meth:`on_message_received` (never raises; a
  listener or ``recv`` that raises reaches :meth:`on_error`, which counts it and keeps the
  Notifier running);
* the safety thread calls :meth:`tick` every ``tick_period_s`` (5 ms), independent of the ROS
  executor: watchdog, heartbeats, the periodic drive command and the safe-stop frames;
* the caller (the node's executor) calls :meth:`command_steer` / :meth:`command_speed`; a valid
  steer command is put on the bus at once (no added latency).

Safety policy (docs/can.md): a missing steer command for ``steer_timeout_s`` (50 ms), a lost
motor-driver heartbeat (``driver_timeout_s``), a driver fault or tilt bit, bus-off, or a latched
e-stop put the bridge in SAFE_STOP: it sends ``STEER_CMD`` rate 0 / DISABLED every 10 ms and the
drive stop frame ``DRIVE_CMD`` STOP every 20 ms (both at once on entry) and reports ERROR. Steer
timeout and heartbeat loss clear by themselves when commands / heartbeats return; the e-stop
latches until :meth:`reset_estop`.

Drive tied to control health (docs/safety.md): the drive speed passes the supervisor's command
gate (:class:`bike_common.command_gate.CommandGate`, on the core's monotonic clock): at most the
``speed_limit`` of ``/bike/supervisor/status`` (:meth:`on_supervisor`); a speed command older
than ``speed_timeout_s`` (300 ms), or a supervisor seen once (or ``require_supervisor``) and
silent for ``supervisor_timeout_s`` (200 ms), ramps the DRIVE_CMD speed down at
``stop_decel`` (the bridge acts as STOPPING on its own). Steer commands that keep arriving
DISABLED for longer than ``steer_timeout_s`` are a SAFE_STOP reason (``steer_disabled``): they
no longer keep the drive running.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import can

from bike_common.command_gate import CommandGate, GateConfig

from .protocol import (
    RX_NAMES,
    RX_REJECT_REASONS,
    Codec,
    RxValidator,
    interpret_error_frame,
    safe_send,
)

__all__ = ["BridgeConfig", "BridgeCore", "ImuSample", "JointSample", "GnssSample",
           "OK", "WARN", "ERROR", "COUNTER_KEYS"]

OK, WARN, ERROR = 0, 1, 2

#: Every counter the core keeps (all start at 0).
COUNTER_KEYS = (
    "rx_total", "rx_decoded", "rx_error_frames", *RX_REJECT_REASONS, "counter_jumps",
    "incomplete_samples", "samples_imu", "samples_joints", "samples_gnss",
    "tx_frames", "tx_buffer_full", "tx_error",
    "commands_steer", "commands_speed", "commands_rejected", "clamped_steer", "clamped_speed",
    "commands_blocked", "watchdog_trips", "heartbeat_losses", "estops", "estop_resets",
    "steer_disabled_trips", "own_stops", "supervisor_rejected",
    "bus_off_events", "error_passive_events", "error_warning_events", "listener_errors",
    "sink_errors",
)

#: Reasons for SAFE_STOP that are errors (they also stop the drive); the others are waits.
ERROR_REASONS = ("estop", "bus_off", "driver_heartbeat_lost", "driver_fault", "tilt",
                 "steer_timeout", "steer_disabled")
WAIT_REASONS = ("driver_not_seen", "no_command")

_HARD_FAULTS = ("FaultOvercurrent", "FaultOvertemp", "FaultUndervoltage", "FaultEncoder")

_GROUPS = {
    "imu": ("IMU_GYRO", "IMU_ACCEL"),
    "joints": ("STEER_ENC", "WHEEL_SPEED"),
    "gnss": ("GNSS_LAT", "GNSS_LON", "GNSS_ACC"),
}
_GROUP_OF = {name: g for g, names in _GROUPS.items() for name in names}


@dataclass(frozen=True)
class ImuSample:
    """IMU sample in imu_link: ``stamp`` [s, frame receive time], gyro [rad/s], accel
    [m/s^2]."""

    stamp: float
    gyro: tuple[float, float, float]
    accel: tuple[float, float, float]


@dataclass(frozen=True)
class JointSample:
    """Encoders: steer angle [rad] and rate [rad/s], rear wheel angle [rad, wrapped] and rate
    [rad/s]."""

    stamp: float
    steer: float
    steer_rate: float
    wheel_angle: float
    wheel_rate: float


@dataclass(frozen=True)
class GnssSample:
    """GNSS fix: lat/lon [deg], alt [m], 1-sigma horizontal (per axis) and vertical [m],
    fix status name (``NO_FIX``/``FIX``/``SBAS_FIX``/``GBAS_FIX``)."""

    stamp: float
    lat: float
    lon: float
    alt: float
    h_acc: float
    v_acc: float
    fix: str

    def cov_enu(self) -> list[float]:
        """Row-major 3x3 diagonal ENU covariance [m^2]."""
        h, v = self.h_acc ** 2, self.v_acc ** 2
        return [h, 0.0, 0.0, 0.0, h, 0.0, 0.0, 0.0, v]


@dataclass
class BridgeConfig:
    """Timing, envelope and policy of the bridge (SI units)."""

    steer_timeout_s: float = 0.05
    driver_timeout_s: float = 0.1
    require_driver: bool = True
    steer_rate_max: float = 10.0
    speed_min: float = 0.0
    speed_max: float = 8.0
    tick_period_s: float = 0.005
    safe_steer_period_s: float = 0.01
    drive_period_s: float = 0.02
    heartbeat_period_s: float = 0.02
    counter_reset_gap_s: float = 1.0
    bus_off_holdoff_s: float = 0.5
    estop_reset_quiet_s: float = 0.3
    wheel_radius_m: float = 0.35
    speed_timeout_s: float = 0.3
    supervisor_timeout_s: float = 0.2
    require_supervisor: bool = False
    stop_decel: float = 1.0


@dataclass
class Sinks:
    """Callbacks for decoded samples and events (any may be None)."""

    imu: Callable[[ImuSample], None] | None = None
    joints: Callable[[JointSample], None] | None = None
    gnss: Callable[[GnssSample], None] | None = None
    event: Callable[[int, str], None] | None = None
    #: lockstep: the virtual ECU's ``SIM_TICK`` (its tick number), bike_can_bridge.lockstep_link
    tick: Callable[[int], None] | None = None


class BridgeCore(can.Listener):
    """See the module docstring.

    Parameters
    ----------
    codec : Codec, optional
    config : BridgeConfig, optional
    sinks : Sinks, optional
    clock : callable
        Monotonic seconds for watchdog and heartbeat ages (tests pass a fake clock).
    record : bool
        Keep every decoded sample in :attr:`samples` (tests, replay comparison).
    lockstep : bool
        Also take the lockstep ECU's ``SIM_TICK`` frames (to ``sinks.tick``); ``clock`` is
        then plant time and the caller runs :meth:`tick` once per plant tick.
    """

    def __init__(self, codec: Codec | None = None, config: BridgeConfig | None = None,
                 sinks: Sinks | None = None, clock: Callable[[], float] = time.monotonic,
                 record: bool = False, lockstep: bool = False):
        self.codec = codec if codec is not None else Codec()
        self.cfg = config if config is not None else BridgeConfig()
        self.sinks = sinks if sinks is not None else Sinks()
        self.clock = clock
        self.record = record
        self._check_envelope()
        self.rx = RxValidator(self.codec, counter_reset_gap_s=self.cfg.counter_reset_gap_s,
                              accept=RX_NAMES + (("SIM_TICK",) if lockstep else ()))
        self.counters = dict.fromkeys(COUNTER_KEYS, 0)
        self.samples: list = []
        self.rx_ages: list[float] = []
        self.lock = threading.RLock()
        self.bus: can.BusABC | None = None
        self.notifier: can.Notifier | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._extra_listeners: list = []
        self.active = False
        self._reset_state()

    def _check_envelope(self) -> None:
        lo, hi = self.codec.signal_range("STEER_CMD", "SteerRateCmd")
        if not 0.0 < self.cfg.steer_rate_max <= min(-lo, hi):
            raise ValueError(f"steer_rate_max {self.cfg.steer_rate_max} outside the DBC range "
                             f"(0, {min(-lo, hi)}]")
        lo, hi = self.codec.signal_range("DRIVE_CMD", "SpeedCmd")
        if not lo <= self.cfg.speed_min <= self.cfg.speed_max <= hi:
            raise ValueError(f"speed envelope [{self.cfg.speed_min}, {self.cfg.speed_max}] "
                             f"outside the DBC range [{lo}, {hi}]")

    def _reset_state(self) -> None:
        self.last_steer_t: float | None = None
        self.last_driver_t: float | None = None
        self.driver_seen = False
        self.driver_values: dict = {}
        self.driver_faults: tuple[str, ...] = ()
        self.tilt = False
        self.speed_cmd: float | None = None
        self.gate = CommandGate(GateConfig(status_timeout_s=self.cfg.supervisor_timeout_s,
                                           speed_timeout_s=self.cfg.speed_timeout_s,
                                           decel_m_s2=self.cfg.stop_decel,
                                           require_supervisor=self.cfg.require_supervisor),
                                now=self.clock())
        self.last_enabled_steer_t: float | None = None
        self.last_steer_enabled = False
        self.drive_speed: float | None = None   # last DRIVE_CMD RUN speed sent
        self.estop_latched = False
        self.estop_last_active_t: float | None = None
        self.bus_off = False
        self.bus_off_clear_since: float | None = None
        self.error_passive = False
        self.last_error: str = ""
        self.reasons: tuple[str, ...] = ()
        self._safe = False
        self._last_safe_steer_t = -math.inf
        self._last_drive_t = -math.inf
        self._last_hb_t = -math.inf
        self._pending: dict[str, tuple[int, dict]] = {}
        self.last_sample: dict[str, object] = {}
        self.distance = 0.0
        self._last_wheel_stamp: float | None = None
        self._listener_error_streak = 0

    # ------------------------------------------------------------------ lifecycle
    def attach(self, bus: can.BusABC) -> None:
        """Use ``bus`` for transmission (no threads; for tests that call :meth:`tick`)."""
        self.bus = bus

    def start_streaming(self, bus: can.BusABC, notifier: bool = True, thread: bool = True,
              listeners: tuple = ()) -> None:
        """Start streaming on ``bus``: the Notifier (this core first, then ``listeners``,
        e.g. a log writer) and the safety thread."""
        with self.lock:
            self.bus = bus
            self.rx.reset()
            self._reset_state()
            self.active = True
            self._stop.clear()
        if notifier:
            self._extra_listeners = list(listeners)
            self.notifier = can.Notifier(bus, [self, *self._extra_listeners], timeout=0.05)
        if thread:
            self._thread = threading.Thread(target=self._safety_loop, name="can-safety",
                                            daemon=True)
            self._thread.start()
        self._event(OK, "streaming")

    def stop_streaming(self, send_disable: bool = True) -> None:
        """Stop streaming: send the disable frames (steer 0 DISABLED, drive STOP), stop the
        safety thread and the Notifier. The bus stays open (the caller closes it)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self.notifier is not None:
            self.notifier.stop(timeout=1.0)
            self.notifier = None
        with self.lock:
            if send_disable and self.bus is not None:
                self.send_disable()
            self.active = False

    def send_disable(self) -> None:
        """Steer rate 0 DISABLED, drive STOP and a heartbeat saying IDLE."""
        with self.lock:
            self._send("STEER_CMD", {"SteerRateCmd": 0.0, "SteerEnable": "DISABLED"})
            self._send("DRIVE_CMD", {"SpeedCmd": 0.0, "DriveMode": "STOP"})
            self._send("BRIDGE_HEARTBEAT", {"BridgeState": "IDLE"})

    def _safety_loop(self) -> None:
        period = self.cfg.tick_period_s
        nxt = time.monotonic()
        while not self._stop.is_set():
            try:
                self.tick()
            except Exception as exc:  # noqa: BLE001 - the safety loop must keep running
                self._event(ERROR, f"tick failed: {exc!r}")
            nxt += period
            delay = nxt - time.monotonic()
            if delay < -period:  # fell behind (machine load): resynchronise
                nxt = time.monotonic()
                delay = 0.0
            self._stop.wait(max(0.0, delay))

    # ------------------------------------------------------------------ transmit
    def _send(self, name: str, signals: dict) -> bool:
        if self.bus is None:
            return False
        # stamped with the send time (kept by sender-stamped buses, protocol.open_bus)
        msg = self.codec.encode(name, signals, timestamp=time.time())
        err = safe_send(self.bus, msg)
        if err is None:
            self.counters["tx_frames"] += 1
            for listener in self._extra_listeners:   # a FrameLog records what was sent
                sent = getattr(listener, "sent", None)
                if sent is not None:
                    sent(msg)
            return True
        self.counters[err] += 1
        return False

    def send_sim_step(self, tick: int) -> bool:
        """Lockstep: let the virtual ECU integrate up to ``tick`` (``SIM_STEP``)."""
        with self.lock:
            return self._send("SIM_STEP", {"Tick": int(tick)})

    # ------------------------------------------------------------------ commands
    def command_steer(self, rate: float, enable: bool = True, now: float | None = None) -> str:
        """A steer-rate command [rad/s]: rejected if not finite (the watchdog keeps running),
        clamped to ``+-steer_rate_max`` (counted), sent at once unless the bridge is in
        SAFE_STOP for another reason. Returns ``sent``, ``clamped``, ``rejected`` or
        ``blocked``."""
        with self.lock:
            now = self.clock() if now is None else now
            self.counters["commands_steer"] += 1
            if not math.isfinite(rate):
                self.counters["commands_rejected"] += 1
                return "rejected"
            result = "sent"
            lim = self.cfg.steer_rate_max
            if abs(rate) > lim:
                rate = math.copysign(lim, rate)
                self.counters["clamped_steer"] += 1
                result = "clamped"
            self.last_steer_t = now
            self.last_steer_enabled = bool(enable)
            if enable:
                self.last_enabled_steer_t = now
            self._evaluate(now)
            if not self.active or self._safe:
                self.counters["commands_blocked"] += 1
                return "blocked"
            self._send("STEER_CMD", {"SteerRateCmd": rate if enable else 0.0,
                                     "SteerEnable": "ENABLED" if enable else "DISABLED"})
            return result

    def command_speed(self, speed: float) -> str:
        """A drive speed [m/s], clamped to ``[speed_min, speed_max]`` (counted); sent by the
        safety loop every ``drive_period_s`` while not in SAFE_STOP."""
        with self.lock:
            self.counters["commands_speed"] += 1
            if not math.isfinite(speed):
                self.counters["commands_rejected"] += 1
                return "rejected"
            result = "accepted"
            clamped = min(max(speed, self.cfg.speed_min), self.cfg.speed_max)
            if clamped != speed:
                self.counters["clamped_speed"] += 1
                result = "clamped"
            first = self.speed_cmd is None
            self.speed_cmd = clamped
            self.gate.on_speed(clamped, self.clock())
            if first:
                self._last_drive_t = -math.inf  # send the first one at the next tick
            return result

    def on_supervisor(self, mode: int, speed_limit: float, lean_limit: float,
                      now: float | None = None, session: int | None = None,
                      arm_seq: int = 0) -> bool:
        """A ``/bike/supervisor/status``: its speed limit gates the drive; False (counted)
        for a bad mode or limit, or another supervisor's (bike_common.command_gate)."""
        with self.lock:
            ok = self.gate.on_status(mode, speed_limit, lean_limit,
                                     self.clock() if now is None else now, session, arm_seq)
            if not ok:
                self.counters["supervisor_rejected"] += 1
            return ok

    def drive_command(self, now: float) -> float | None:
        """The speed the periodic DRIVE_CMD carries now (through the gate), None before the
        first speed command while no stop is due."""
        before = self.gate.own_stops
        v = self.gate.speed(now)
        if self.gate.own_stops != before:
            self.counters["own_stops"] += 1
            self._event(ERROR, f"acting as STOPPING on its own ({self.gate.reason}): drive "
                               f"ramps down at {self.cfg.stop_decel:g} m/s^2")
        if v is None:
            return self.speed_cmd
        return min(max(v, self.cfg.speed_min), self.cfg.speed_max)

    def reset_estop(self, now: float | None = None) -> tuple[bool, str]:
        """Clear the e-stop latch, refused while ACTIVE frames still arrive (the button is
        held). On success a RELEASED e-stop frame (source BRIDGE) tells the driver too."""
        with self.lock:
            now = self.clock() if now is None else now
            if not self.estop_latched:
                return True, "no e-stop latched"
            if (self.estop_last_active_t is not None
                    and now - self.estop_last_active_t < self.cfg.estop_reset_quiet_s):
                return False, "e-stop still active on the bus"
            self.estop_latched = False
            self.counters["estop_resets"] += 1
            self._send("ESTOP", {"EStopActive": "RELEASED", "EStopSource": "BRIDGE"})
            self._event(WARN, "e-stop reset")
            return True, "e-stop reset"

    # ------------------------------------------------------------------ safety evaluation
    def _evaluate(self, now: float) -> tuple[str, ...]:
        r = []
        if self.estop_latched:
            r.append("estop")
        if self.bus_off:
            r.append("bus_off")
        if self.cfg.require_driver:
            if not self.driver_seen:
                r.append("driver_not_seen")
            elif now - self.last_driver_t > self.cfg.driver_timeout_s:
                r.append("driver_heartbeat_lost")
        if self.driver_faults:
            r.append("driver_fault")
        if self.tilt:
            r.append("tilt")
        if self.last_steer_t is None:
            r.append("no_command")
        elif now - self.last_steer_t > self.cfg.steer_timeout_s:
            r.append("steer_timeout")
        elif not self.last_steer_enabled and (
                self.last_enabled_steer_t is None
                or now - self.last_enabled_steer_t > self.cfg.steer_timeout_s):
            r.append("steer_disabled")
        reasons = tuple(r)
        if reasons != self.reasons:
            new = set(reasons) - set(self.reasons)
            if "steer_timeout" in new:
                self.counters["watchdog_trips"] += 1
            if "steer_disabled" in new:
                self.counters["steer_disabled_trips"] += 1
            if "driver_heartbeat_lost" in new:
                self.counters["heartbeat_losses"] += 1
            errs = [x for x in reasons if x in ERROR_REASONS]
            if errs and new & set(ERROR_REASONS):
                self._event(ERROR, "SAFE_STOP: " + ",".join(errs))
            elif not errs and set(self.reasons) & set(ERROR_REASONS):
                self._event(OK, "safe stop cleared" + (f" (waiting: {','.join(reasons)})"
                                                       if reasons else ""))
            self.reasons = reasons
        was_safe = self._safe
        self._safe = bool(reasons)
        if self._safe and not was_safe:  # entry: the safe frames go out at once
            self._last_safe_steer_t = -math.inf
            self._last_drive_t = -math.inf
        return reasons

    def level(self) -> int:
        with self.lock:
            if any(x in ERROR_REASONS for x in self.reasons):
                return ERROR
            if self.reasons or self.error_passive:
                return WARN
            return OK

    def bridge_state(self) -> str:
        if not self.active:
            return "IDLE"
        if self.estop_latched:
            return "ESTOP"
        return "SAFE_STOP" if self._safe else "ACTIVE"

    def tick(self, now: float | None = None) -> None:
        """One safety-loop step (every ``tick_period_s``): evaluate the watchdogs and send the
        frames that are due."""
        with self.lock:
            if not self.active:
                return
            now = self.clock() if now is None else now
            reasons = self._evaluate(now)
            drive_stop = any(x in ERROR_REASONS for x in reasons)
            if self._safe and now - self._last_safe_steer_t >= self.cfg.safe_steer_period_s - 1e-6:
                self._last_safe_steer_t = now
                self._send("STEER_CMD", {"SteerRateCmd": 0.0, "SteerEnable": "DISABLED"})
            if now - self._last_drive_t >= self.cfg.drive_period_s - 1e-6:
                if drive_stop:
                    self._last_drive_t = now
                    self._send("DRIVE_CMD", {"SpeedCmd": 0.0, "DriveMode": "STOP"})
                else:
                    v = self.drive_command(now)
                    if v is not None:
                        self._last_drive_t = now
                        self.drive_speed = v
                        self._send("DRIVE_CMD", {"SpeedCmd": v, "DriveMode": "RUN"})
            if now - self._last_hb_t >= self.cfg.heartbeat_period_s - 1e-6:
                self._last_hb_t = now
                self._send("BRIDGE_HEARTBEAT", {"BridgeState": self.bridge_state()})

    # ------------------------------------------------------------------ receive
    def on_message_received(self, msg: can.Message) -> None:
        """The receive path (Notifier thread). Never raises: every frame ends in exactly one
        of ``rx_decoded``, ``rx_error_frames`` or a reject counter."""
        with self.lock:
            self.counters["rx_total"] += 1
            if msg.arbitration_id == 0x191 and msg.timestamp:  # IMU_ACCEL: frame age at rx
                self.rx_ages.append(time.time() - msg.timestamp)
            try:
                res = self.rx.check(msg)
            except Exception:  # noqa: BLE001 - defensive: count, never raise
                self.counters["decode_error"] += 1
                return
            if res.status == "error_frame":
                self.counters["rx_error_frames"] += 1
                self._on_error_frame(msg)
                return
            if res.status != "ok":
                self.counters[res.status] += 1
                return
            self.counters["rx_decoded"] += 1
            self.counters["counter_jumps"] += res.counter_jump
            try:
                self._dispatch(res.name, res.values, msg)
            except Exception as exc:  # noqa: BLE001 - a sink failed: count and carry on
                self.counters["sink_errors"] += 1
                self.last_error = f"sink: {exc!r}"
            self._listener_error_streak = 0

    def on_error(self, exc: Exception) -> None:
        """Notifier hook: an exception in ``bus.recv`` or in another listener. Counted; the
        Notifier keeps receiving. Repeated errors (a dead interface) are throttled."""
        with self.lock:
            self.counters["listener_errors"] += 1
            self.last_error = repr(exc)
            self._listener_error_streak += 1
            streak = self._listener_error_streak
        if streak > 3:
            time.sleep(0.01)

    def stop(self) -> None:
        """``can.Listener`` API (the Notifier calls it when it stops): nothing to release."""

    def _dispatch(self, name: str, v: dict, msg: can.Message) -> None:
        now = self.clock()
        if name == "DRIVER_STATUS":
            self.last_driver_t = now
            self.driver_seen = True
            self.driver_values = v
            self.driver_faults = tuple(f for f in _HARD_FAULTS if v[f])
            self.tilt = bool(v["FaultTilt"])
            if self.bus_off:
                if self.bus_off_clear_since is None:
                    self.bus_off_clear_since = now
                elif now - self.bus_off_clear_since >= self.cfg.bus_off_holdoff_s:
                    self._clear_bus_off("traffic resumed")
            return
        if name == "SIM_TICK":
            if self.sinks.tick is not None:
                self.sinks.tick(int(v["Tick"]))
            return
        if name == "ESTOP":
            if v["EStopActive"] == "ACTIVE":
                self.estop_last_active_t = now
                if not self.estop_latched:
                    self.estop_latched = True
                    self.counters["estops"] += 1
                    self._evaluate(now)
                    self._event(ERROR, f"E-STOP from {v['EStopSource']}")
                    self.tick(now)  # stop frames at once, not at the next tick
            return
        group = _GROUP_OF.get(name)
        if group is None:
            return
        counter = v["Counter"]
        pend = self._pending.get(group)
        if pend is None or pend[0] != counter:
            if pend is not None:
                self.counters["incomplete_samples"] += 1
            pend = (counter, {})
            self._pending[group] = pend
        pend[1][name] = (float(msg.timestamp or 0.0), v)
        if len(pend[1]) == len(_GROUPS[group]):
            del self._pending[group]
            self._emit(group, pend[1])

    def _emit(self, group: str, parts: dict) -> None:
        stamp = min(ts for ts, _ in parts.values())
        if group == "imu":
            g, a = parts["IMU_GYRO"][1], parts["IMU_ACCEL"][1]
            s = ImuSample(stamp, (g["GyroX"], g["GyroY"], g["GyroZ"]),
                          (a["AccelX"], a["AccelY"], a["AccelZ"]))
            sink = self.sinks.imu
        elif group == "joints":
            e, w = parts["STEER_ENC"][1], parts["WHEEL_SPEED"][1]
            s = JointSample(stamp, e["SteerAngle"], e["SteerRate"], w["WheelAngle"],
                            w["WheelRate"])
            if self._last_wheel_stamp is not None:
                dt = stamp - self._last_wheel_stamp
                if 0.0 < dt < 1.0:
                    self.distance += abs(s.wheel_rate) * self.cfg.wheel_radius_m * dt
            self._last_wheel_stamp = stamp
            sink = self.sinks.joints
        else:
            la, lo, ac = parts["GNSS_LAT"][1], parts["GNSS_LON"][1], parts["GNSS_ACC"][1]
            fix = la["FixStatus"]
            s = GnssSample(stamp, la["Latitude"], lo["Longitude"], ac["Altitude"],
                           ac["HorizontalAccuracy"], ac["VerticalAccuracy"],
                           getattr(fix, "name", str(fix)))
            sink = self.sinks.gnss
        self.counters["samples_" + group] += 1
        self.last_sample[group] = s
        if self.record:
            self.samples.append(s)
        if sink is not None:
            sink(s)

    def _on_error_frame(self, msg: can.Message) -> None:
        info = interpret_error_frame(msg)
        self.last_error = info.describe()
        now = self.clock()
        if info.bus_off:
            self.counters["bus_off_events"] += 1
            self.bus_off_clear_since = None
            if not self.bus_off:
                self.bus_off = True
                self._evaluate(now)
                self._event(ERROR, f"bus-off ({info.describe()})")
                self.tick(now)
        if info.error_passive and not self.error_passive:
            self.counters["error_passive_events"] += 1
            self.error_passive = True
            self._event(WARN, f"error-passive ({info.describe()})")
        if info.warning:
            self.counters["error_warning_events"] += 1
        if info.back_to_active or info.restarted:
            self.error_passive = False
            if info.restarted and self.bus_off:
                self._clear_bus_off("controller restarted")

    def _clear_bus_off(self, why: str) -> None:
        self.bus_off = False
        self.bus_off_clear_since = None
        self._event(WARN, f"bus-off cleared: {why}")

    def _event(self, level: int, text: str) -> None:
        if self.sinks.event is not None:
            try:
                self.sinks.event(level, text)
            except Exception:  # noqa: BLE001
                self.counters["sink_errors"] += 1

    # ------------------------------------------------------------------ status
    def status(self) -> dict:
        """Level, message and every counter (for /diagnostics)."""
        with self.lock:
            if self.active:
                self._evaluate(self.clock())
            lvl = self.level()
            reasons = ",".join(self.reasons) or "none"
            msg = {OK: "streaming", WARN: f"waiting ({reasons})",
                   ERROR: f"SAFE_STOP ({reasons})"}[lvl] if self.active else "inactive"
            if lvl == WARN and self.error_passive and not self.reasons:
                msg = "error-passive"
            out = {"level": lvl, "message": msg, "state": self.bridge_state(),
                   "reasons": reasons, "estop_latched": self.estop_latched,
                   "bus_off": self.bus_off, "error_passive": self.error_passive,
                   "driver_faults": ",".join(self.driver_faults) or "none",
                   "tilt": self.tilt, "last_error": self.last_error,
                   "distance_m": round(self.distance, 3),
                   "gate": self.gate.reason or "ok", "drive_speed": self.drive_speed}
            out.update(self.counters)
            return out

    def rejected_total(self) -> int:
        return sum(self.counters[k] for k in RX_REJECT_REASONS)

