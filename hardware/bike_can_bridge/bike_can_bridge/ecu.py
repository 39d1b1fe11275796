"""Virtual bike ECU: the motor driver, IMU and GNSS firmware on a CAN bus, with the simulated
bike inside (no rclpy).

It speaks ``bike.dbc`` exactly as the real bike's microcontrollers are specified to:

* receives ``STEER_CMD`` (applied when ENABLED), ``DRIVE_CMD`` (RUN: speed; STOP: speed 0),
  ``BRIDGE_HEARTBEAT`` and ``ESTOP`` (latched until a RELEASED frame), validated with the same
  length/checksum/counter checks as the bridge;
* integrates :class:`bike_model.sim_plant.SimPlant` (the sim plant node's own plant: bike_model
  plant at 1 kHz, Sec. V-A disturbance, sensors, launch rig) in real time;
* sends ``STEER_ENC``, ``WHEEL_SPEED``, ``IMU_GYRO``, ``IMU_ACCEL`` per sensor sample
  (100 Hz), ``GNSS_LAT``/``GNSS_LON``/``GNSS_ACC`` per fix (10 Hz) and ``DRIVER_STATUS`` (the
  heartbeat, 50 Hz);
* its own protections: no ``STEER_CMD`` for ``steer_cmd_timeout_s`` (100 ms) -> steer rate 0;
  no bridge heartbeat for ``bridge_timeout_s`` (200 ms) -> steer 0 and drive stop; no
  ``DRIVE_CMD`` RUN for ``drive_cmd_timeout_s`` (300 ms) after the first -> the drive ramps
  down at ``drive_stop_decel`` (1 m/s^2: the drive never keeps its last speed on its own,
  docs/safety.md); fall -> ``FaultTilt``;
* the launch rig keeps the bike's launch speed while it holds the bike, as on the sim plant
  node (which applies no drive speed while held): ``DRIVE_CMD`` frames and the bridge-timeout
  drive stop that come while the rig holds it are counted (``held_drive``) and not applied,
  and the drive-command timeout starts with the first RUN after the release. A stall while
  the nodes start (a lost heartbeat, a gap in the speed commands) thus does not release the
  bike with its drive stopped or ramping down; the first DRIVE_CMD after the release sets the
  drive. An e-stop always stops the drive;
* lockstep (``lockstep``: ``bike run --plant can --lockstep``, docs/can.md): plant time
  is no longer the wall clock. The ECU sends nothing until the bridge's first ``SIM_STEP``
  (tick 0); each ``SIM_STEP`` with the next tick number integrates one 10 ms tick with the
  commands held (the commands answering the tick precede it on the bus), sends the tick's
  frames, stamped ``LOCKSTEP_T0_S`` + plant time (the /clock the bridge publishes), and then
  ``SIM_TICK``. The protections and the fault windows run on plant time; the two sim frames
  are the simulator's own and pass any injected bus fault;
* fault injection for ``bike faults run`` (``--fault NAME:AT[:SECONDS]``, ride time since the
  launch rig's release, :mod:`bike_common.fault_windows`): ``bus-off`` (no frame in or out
  for SECONDS, as a driver whose CAN controller went bus-off), ``silent`` (nothing sent
  from AT on, for SECONDS or for good), ``imu-dropout`` and ``gnss-loss`` (that sensor's
  frames are not sent, as ``plant_node``'s faults of the same names; counted in
  ``sensor_fault_dropped``); the physics goes on.

Use it in-process (``VirtualEcu(bus, ...)``, :meth:`VirtualEcu.start_thread`) or as the console
script ``virtual_ecu`` / ``bike can ecu``.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
import time
from dataclasses import dataclass

import can

from bike_common.fault_windows import FaultSchedule

from .args import sim_options
from .protocol import TX_NAMES, Codec, RxValidator, close_bus, delay_summary, open_bus, safe_send

__all__ = ["EcuConfig", "LOCKSTEP_T0_S", "LOCKSTEP_TICK_S", "VirtualEcu", "main"]

#: lockstep: plant time 0 is this stamp [s] (as the sim plant node's /clock: every stamp > 0)
LOCKSTEP_T0_S = 1.0
#: lockstep: one tick [s] (the sensors' 100 Hz)
LOCKSTEP_TICK_S = 0.01


@dataclass
class EcuConfig:
    """Protections and rates of the virtual driver (SI units)."""

    steer_cmd_timeout_s: float = 0.1
    bridge_timeout_s: float = 0.2
    status_period_s: float = 0.02
    loop_period_s: float = 0.005   # longest sleep of the loop (it wakes when a frame is due)
    drive_cmd_timeout_s: float = 0.3
    drive_stop_decel: float = 1.0


def _clip(codec: Codec, name: str, signal_name: str, value: float) -> float:
    lo, hi = codec.signal_range(name, signal_name)
    return min(max(float(value), lo), hi)


class VirtualEcu:
    """See the module docstring.

    Parameters
    ----------
    bus : can.BusABC
    sim : bike_model.sim_plant.SimPlant, optional
        Default: :meth:`make_sim` with its defaults.
    codec : Codec, optional
    config : EcuConfig, optional
    clock : callable
        Monotonic seconds; plant time is ``clock() - t0``.
    wait_for_bridge : bool
        Plant time 0 (the launch rig starts rolling the bike) at the first valid frame from
        the bridge instead of at construction; until then the ECU sends nothing. The server
        and the ``virtual_ecu`` script start before the graph's nodes: with the clock running
        from their start, the rig had rolled the bike 2-5 m further along the track by the
        time the controllers took over than from the sim plant node (which starts with
        them), and the CAN rides that started past x = 15 m on the short track had 3-60x
        the MSE of those that started before it (11 rides, seed 1).
    lockstep : bool
        Stepped by the bridge's ``SIM_STEP`` frames (module docstring); ``clock`` is then
        plant time and ``wait_for_bridge`` holds until tick 0.
    """

    def __init__(self, bus: can.BusABC, sim=None, codec: Codec | None = None,
                 config: EcuConfig | None = None, clock=time.monotonic, verbose: bool = False,
                 faults: dict | None = None, wait_for_bridge: bool = False,
                 lockstep: bool = False):
        self.bus = bus
        self.lockstep = bool(lockstep)
        self.ls_tick: int | None = None   # lockstep: the tick last sent (None: not started)
        self.ls_t = 0.0                   # lockstep: plant time [s]
        if self.lockstep:
            clock, wait_for_bridge = (lambda: self.ls_t), True
        self.sim = sim if sim is not None else self.make_sim()
        self.codec = codec if codec is not None else Codec()
        self.cfg = config if config is not None else EcuConfig()
        self.clock = clock
        self.verbose = verbose
        self.rx = RxValidator(self.codec, accept=(*TX_NAMES, "ESTOP")
                              + (("SIM_STEP",) if self.lockstep else ()))
        self._sim_step_id = self.codec.by_name["SIM_STEP"].frame_id
        self.t0 = clock()
        # wall time (time.time(), the ROS clock) of plant time 0: sensor frames carry the wall
        # time of their sample (see _send_event); in lockstep the /clock of plant time 0
        self.wall_t0 = LOCKSTEP_T0_S if self.lockstep else time.time()
        self.waiting_for_bridge = bool(wait_for_bridge)
        self.lock = threading.RLock()
        self.counters = dict.fromkeys((
            "rx_total", "rx_ok", "rx_rejected", "steer_cmds", "steer_enabled", "drive_run",
            "drive_stop", "bridge_heartbeats", "estop_frames", "tx_frames", "tx_failed",
            "saturated", "cmd_timeouts", "bridge_timeouts", "drive_timeouts",
            "rx_fault_dropped", "tx_fault_dropped", "held_drive", "sensor_fault_dropped",
            "sim_steps", "sim_steps_ignored"), 0)
        self.rejects: dict[str, int] = {}
        #: injected faults (``bus-off``, ``silent``: FaultWindow by name)
        self.faults_injected = FaultSchedule(
            dict(faults or {}),
            on_start=lambda name, t, w: self._say(
                f"FAULT injected at ride time {t:.2f} s: {name}"
                + (f" for {w.duration:g} s" if w.duration else " from now on")))
        self.estop = False
        self.last_steer_t: float | None = None
        self.last_steer: tuple[float, bool] = (0.0, False)
        self.first_steer: tuple[float, float] | None = None
        self.last_drive_stop_t: float | None = None
        self.last_drive_run_t: float | None = None
        self.drive_timeout = False
        self._ramp: tuple[float, float] | None = None   # (start time, start speed)
        self.last_hb_t: float | None = None
        self.cmd_timeout = False
        self.bridge_timeout = False
        self.faults = dict.fromkeys(("FaultOvercurrent", "FaultOvertemp", "FaultUndervoltage",
                                     "FaultEncoder"), 0)
        self.heartbeat_enabled = True
        self._next_status = 0.0
        self._group_counter = {"imu": 0, "joints": 0, "gnss": 0}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        #: STEER_CMD transport delay [s]: receive time minus the frame's timestamp (the bridge's
        #: send time on a bus that preserves sender timestamps, see protocol.open_bus)
        self.cmd_delays: list[float] = []
        #: IMU sample: send time minus sample time [s] (how late this loop puts it out)
        self.send_lags: list[float] = []

    # ------------------------------------------------------------------ construction
    @staticmethod
    def make_sim(track: str | None = "short", speed: float = 14 / 3.6, seed: int = 0,
                 disturbance: bool = True, min_hold_s: float = 1.0, params=None,
                 gnss_sigma_m: float = 0.02, initial_lean_rad: float = 0.0,
                 plant_model: str = "whipple", whipple_params="paper", mu: float = 0.7,
                 tyre: str = "adams", steer: str = "motor", truth_perturb: float = 0.0):
        """A SimPlant at the start pose of ``track`` (None: origin, heading +x) rolling at
        ``speed`` [m/s], held by the launch rig until the first ENABLED steer command and at
        least ``min_hold_s``; ``plant_model`` ``pointmass`` or ``whipple`` (with its parameter
        set, tyre friction ``mu``, tyre and steer models and truth perturbation;
        bike_model.plants). A bad value raises a one-line ValueError."""
        from bike_model.sim_plant import SimPlant, SimPlantConfig

        x0 = (0.0, 0.0, 0.0)
        if track:
            from bike_model.track import load_track

            tr = load_track(track)
            x0 = (float(tr.xy[0, 0]), float(tr.xy[0, 1]), float(tr.psi[0]))
        cfg = SimPlantConfig(seed=seed, disturbance=disturbance, min_hold_s=min_hold_s,
                             gnss_sigma_m=gnss_sigma_m, initial_lean_rad=initial_lean_rad,
                             plant_model=plant_model, whipple_params=whipple_params, mu=mu,
                             tyre=tyre, steer=steer, truth_perturb=truth_perturb)
        return SimPlant(params, cfg, x0=x0, v0=speed)

    # ------------------------------------------------------------------ receive
    def handle(self, msg: can.Message, now: float | None = None) -> None:
        """Apply one received frame."""
        with self.lock:
            now = self.clock() if now is None else now
            self.counters["rx_total"] += 1
            if self.lockstep and msg.arbitration_id == self._sim_step_id:
                res = self.rx.check(msg)   # the simulator's own frame: no bus fault drops it
                if res.status == "ok":
                    self._sim_step(int(res.values["Tick"]))
                else:
                    self.counters["rx_rejected"] += 1
                    self.rejects[res.status] = self.rejects.get(res.status, 0) + 1
                return
            if self._fault("bus-off"):
                self.counters["rx_fault_dropped"] += 1
                return
            res = self.rx.check(msg)
            if res.status != "ok":
                if res.status != "not_for_us" and res.status != "unknown_id":
                    self.counters["rx_rejected"] += 1
                    self.rejects[res.status] = self.rejects.get(res.status, 0) + 1
                return
            self.counters["rx_ok"] += 1
            if self.waiting_for_bridge and not self.lockstep:
                self._start_clock(now)
            v = res.values
            if res.name in ("STEER_CMD", "DRIVE_CMD", "ESTOP") and not self.lockstep:
                # integrate up to the arrival with the previous command first (zero-order hold
                # from the arrival on, like the sim plant node), sending what fell due (in
                # lockstep only SIM_STEP integrates: the command holds over the next tick)
                self._advance(now)
            if res.name == "STEER_CMD":
                self.counters["steer_cmds"] += 1
                if msg.timestamp and msg.timestamp > 1e9 and not self.lockstep:
                    self.cmd_delays.append(time.time() - msg.timestamp)
                enabled = v["SteerEnable"] == "ENABLED"
                rate = float(v["SteerRateCmd"])
                self.last_steer_t = now
                self.last_steer = (rate, enabled)
                self.cmd_timeout = False
                if enabled and not self.estop and not self.bridge_timeout:
                    self.counters["steer_enabled"] += 1
                    if self.first_steer is None:
                        self.first_steer = (now - self.t0, rate)
                        self._say(f"first enabled steer command: {rate:+.3f} rad/s "
                                  f"at t={now - self.t0:.3f} s")
                    self.sim.command(steer_rate=rate)
                else:
                    self.sim.steer_rate_cmd = 0.0
            elif res.name == "DRIVE_CMD":
                stop = v["DriveMode"] != "RUN"
                if stop:
                    if self.last_drive_stop_t is None:
                        self._say(f"drive stop frame at t={now - self.t0:.3f} s"
                                  + (" (held: the rig keeps the launch speed)"
                                     if self.sim.held else ""))
                    self.counters["drive_stop"] += 1
                    self.last_drive_stop_t = now
                if self.sim.held and not self.estop:   # the rig's speed (module docstring)
                    self.counters["held_drive"] += 1
                    self.counters["drive_run"] += not stop
                elif v["DriveMode"] == "RUN" and not self.estop and not self.bridge_timeout:
                    self.counters["drive_run"] += 1
                    self.last_drive_run_t = now
                    if self.drive_timeout:
                        self._say("drive commands back")
                    self.drive_timeout = False
                    self._ramp = None
                    self.sim.command(speed=float(v["SpeedCmd"]))
                else:
                    self._drive_stop()
            elif res.name == "BRIDGE_HEARTBEAT":
                self.counters["bridge_heartbeats"] += 1
                self.last_hb_t = now
                if self.bridge_timeout:
                    self._say("bridge heartbeat back")
                self.bridge_timeout = False
            elif res.name == "ESTOP":
                self.counters["estop_frames"] += 1
                active = v["EStopActive"] == "ACTIVE"
                if active and not self.estop:
                    self._say(f"E-STOP from {v['EStopSource']}")
                elif not active and self.estop:
                    self._say("e-stop released")
                self.estop = active
                if active:
                    self._safe_outputs()

    def _safe_outputs(self) -> None:
        self.sim.steer_rate_cmd = 0.0
        self.sim.command(speed=0.0)

    def _drive_stop(self) -> None:
        """Drive speed 0, except while the launch rig holds the bike (it keeps the launch
        speed: counted in ``held_drive``; see the module docstring)."""
        if self.sim.held and not self.estop:
            self.counters["held_drive"] += 1
            return
        self.sim.command(speed=0.0)

    # ------------------------------------------------------------------ transmit
    def _send(self, name: str, signals: dict, counter: int | None = None,
              timestamp: float | None = None, sim: bool = False) -> None:
        """One frame; dropped (counted) under an injected bus-off or silence, unless it is
        one of the simulator's own lockstep frames (``sim``)."""
        if not sim and (self._fault("bus-off") or self._fault("silent")):
            self.counters["tx_fault_dropped"] += 1
            return
        msg = self.codec.encode(name, signals, counter=counter,
                                timestamp=time.time() if timestamp is None else timestamp)
        if safe_send(self.bus, msg) is None:
            self.counters["tx_frames"] += 1
        else:
            self.counters["tx_failed"] += 1

    def _fault(self, name: str) -> bool:
        """An injected fault window of ``name`` holds now (plant time)."""
        return self.faults_injected.active(name, self.sim.t, self.sim.held)

    def _sat(self, name: str, sig: str, value: float) -> float:
        c = _clip(self.codec, name, sig, value)
        if c != value:
            self.counters["saturated"] += 1
        return c

    def _send_event(self, ev) -> None:
        """The frames of one sensor sample, back to back, every one stamped with the wall time
        of the sample (``wall_t0 + ev.t``): the instant a real-time sensor puts it on the wire.
        On a bus that keeps sender timestamps (python-can-remote / virtual opened with
        ``preserve_timestamps``, protocol.open_bus) the bridge's sample stamp is then the
        measurement time, as with the sim plant node, instead of the time this process got
        round to sending (scheduling jitter of a Python loop on a loaded machine, up to tens of
        ms, which the estimator and the balance PID would see as sample-interval jitter)."""
        ts = self.wall_t0 + ev.t
        if (ev.kind == "imu" and self._fault("imu-dropout")) or (
                ev.kind == "gnss" and self._fault("gnss-loss")):
            self.counters["sensor_fault_dropped"] += 1
            return
        if ev.kind == "imu":
            if not self.lockstep:
                self.send_lags.append(time.time() - ts)
            c = self._group_counter["imu"] = (self._group_counter["imu"] + 1) & 0x0F
            g, a = ev.data.gyro, ev.data.accel
            self._send("IMU_GYRO", {f"Gyro{ax}": self._sat("IMU_GYRO", f"Gyro{ax}", g[i])
                                    for i, ax in enumerate("XYZ")}, counter=c, timestamp=ts)
            self._send("IMU_ACCEL", {f"Accel{ax}": self._sat("IMU_ACCEL", f"Accel{ax}", a[i])
                                     for i, ax in enumerate("XYZ")}, counter=c, timestamp=ts)
        elif ev.kind == "joints":
            c = self._group_counter["joints"] = (self._group_counter["joints"] + 1) & 0x0F
            d = ev.data
            self._send("STEER_ENC", {
                "SteerAngle": self._sat("STEER_ENC", "SteerAngle", d["steer"]),
                "SteerRate": self._sat("STEER_ENC", "SteerRate", d["steer_rate"])},
                counter=c, timestamp=ts)
            self._send("WHEEL_SPEED", {
                "WheelRate": self._sat("WHEEL_SPEED", "WheelRate", d["wheel_rate"]),
                "WheelAngle": self._sat("WHEEL_SPEED", "WheelAngle", d["wheel_angle"])},
                counter=c, timestamp=ts)
        elif ev.kind == "gnss":
            c = self._group_counter["gnss"] = (self._group_counter["gnss"] + 1) & 0x0F
            f = ev.data
            self._send("GNSS_LAT", {"Latitude": f.lat, "FixStatus": "FIX"}, counter=c, timestamp=ts)
            self._send("GNSS_LON", {"Longitude": f.lon}, counter=c, timestamp=ts)
            self._send("GNSS_ACC", {
                "HorizontalAccuracy": self._sat("GNSS_ACC", "HorizontalAccuracy",
                                                math.sqrt(f.cov_enu[0, 0])),
                "VerticalAccuracy": self._sat("GNSS_ACC", "VerticalAccuracy",
                                              math.sqrt(f.cov_enu[2, 2])),
                "Altitude": self._sat("GNSS_ACC", "Altitude", f.alt)}, counter=c, timestamp=ts)

    def driver_state(self) -> str:
        if self.estop:
            return "ESTOP"
        if any(self.faults.values()):
            return "FAULT"
        if self.sim.held:
            return "HELD"
        rate, enabled = self.last_steer
        return "ENABLED" if enabled and not self.cmd_timeout and not self.bridge_timeout \
            else "DISABLED"

    def send_status(self) -> None:
        sig = dict(self.faults)
        sig.update(FaultCmdTimeout=int(self.cmd_timeout),
                   FaultBridgeTimeout=int(self.bridge_timeout),
                   FaultTilt=int(self.sim.fallen), FaultEStop=int(self.estop),
                   DriverState=self.driver_state())
        self._send("DRIVER_STATUS", sig)

    def press_estop(self, active: bool = True, source: str = "DRIVER") -> None:
        """Send an e-stop frame (as the bike's e-stop button wired to the driver would) and
        apply it locally."""
        with self.lock:
            self._send("ESTOP", {"EStopActive": "ACTIVE" if active else "RELEASED",
                                 "EStopSource": source})
            self.estop = active
            if active:
                self._safe_outputs()

    # ------------------------------------------------------------------ time
    def _advance(self, now: float) -> None:
        for ev in self.sim.advance_to(now - self.t0):
            self._send_event(ev)

    def _start_clock(self, now: float) -> None:
        """Plant time 0 now (``wait_for_bridge``: the bridge's first frame)."""
        self.waiting_for_bridge = False
        self.t0 = now
        self.wall_t0 = time.time()
        self._say("bridge up: plant time 0, the launch rig rolls")

    def step(self, now: float | None = None) -> None:
        """Advance the plant to ``now`` (plant time ``now - t0``), apply the protections and
        send every frame that fell due."""
        with self.lock:
            now = self.clock() if now is None else now
            if self.waiting_for_bridge:
                return
            self._protect(now)
            self._advance(now)
            self._status_due(now)

    def _sim_step(self, tick: int) -> None:
        """Lockstep: ``SIM_STEP`` ``tick``. Tick 0 starts the plant (its samples at plant
        time 0); the next tick integrates one tick from the current one, the protections
        applied at its start (the commands held over it); any other is counted and ignored
        (a repeated frame). Then the tick's frames and ``SIM_TICK``."""
        if self.ls_tick is None and tick == 0:
            self.waiting_for_bridge = False
            self.ls_tick, self.ls_t, self.t0 = 0, 0.0, 0.0
            self._say("lockstep: tick 0, the launch rig rolls")
        elif self.ls_tick is not None and tick == self.ls_tick + 1:
            self._protect(self.ls_t)
            self.ls_tick = tick
            self.ls_t = tick * LOCKSTEP_TICK_S
        else:
            self.counters["sim_steps_ignored"] += 1
            return
        self.counters["sim_steps"] += 1
        self._advance(self.ls_t)
        self._status_due(self.ls_t)
        self._send("SIM_TICK", {"Tick": tick}, timestamp=self.wall_t0 + self.ls_t, sim=True)

    def _protect(self, now: float) -> None:
        """The driver's own protections at ``now`` (module docstring)."""
        if self.last_steer_t is not None and not self.cmd_timeout \
                and now - self.last_steer_t > self.cfg.steer_cmd_timeout_s:
            self.cmd_timeout = True
            self.counters["cmd_timeouts"] += 1
            self.sim.steer_rate_cmd = 0.0
        if self.last_hb_t is not None and not self.bridge_timeout \
                and now - self.last_hb_t > self.cfg.bridge_timeout_s:
            self.bridge_timeout = True
            self.counters["bridge_timeouts"] += 1
            self._say("bridge heartbeat lost: steer 0, drive stop")
            self.sim.steer_rate_cmd = 0.0
            self._drive_stop()
        if self.last_drive_run_t is not None and not self.drive_timeout \
                and now - self.last_drive_run_t > self.cfg.drive_cmd_timeout_s:
            self.drive_timeout = True
            self.counters["drive_timeouts"] += 1
            self._ramp = (self.last_drive_run_t + self.cfg.drive_cmd_timeout_s,
                          self.sim.speed_cmd)
            self._say("no drive command: the drive ramps down")
        if self._ramp is not None:
            t_r, v_r = self._ramp
            v = max(0.0, v_r - self.cfg.drive_stop_decel * max(0.0, now - t_r))
            self.sim.command(speed=min(v, self.sim.speed_cmd))

    def _status_due(self, now: float) -> None:
        if self.heartbeat_enabled and now - self.t0 >= self._next_status - 1e-6:
            nxt = self._next_status + self.cfg.status_period_s
            if nxt <= now - self.t0:  # far behind (machine load): resynchronise
                nxt = now - self.t0 + self.cfg.status_period_s
            self._next_status = nxt
            self.send_status()

    def next_due(self) -> float:
        """Clock time of the next thing to send: the next sensor sample (IMU/encoders at
        100 Hz, GNSS at 10 Hz) or the next DRIVER_STATUS."""
        if self.waiting_for_bridge:
            return self.clock() + self.cfg.loop_period_s
        sim = self.sim
        t = min(sim._next_imu, sim._next_gnss) if sim._sampled_start else 0.0
        if self.heartbeat_enabled:
            t = min(t, self._next_status)
        return self.t0 + t

    def run(self, duration: float | None = None) -> None:
        """Real-time loop until :meth:`stop` (or ``duration`` s).

        Event driven: it sleeps in ``bus.recv`` until the next sample or status frame is due
        (:meth:`next_due`, at most ``loop_period_s``), so a sample goes out at its instant and
        not up to a loop period later, and a received command is applied at once
        (:meth:`handle` integrates the plant up to the arrival first, as the sim plant node
        does). The plant itself is integrated at its own fixed step (1 kHz) in
        :meth:`step`, however long the sleep was."""
        if self.lockstep:
            self._run_lockstep(duration)
            return
        end = None if duration is None else self.clock() + duration
        while not self._stop.is_set() and (end is None or self.clock() < end):
            due = min(self.next_due(), self.clock() + self.cfg.loop_period_s)
            try:
                msg = self.bus.recv(timeout=max(0.0, due - self.clock()))
            except Exception as exc:
                if self._stop.is_set():  # asked to stop, the bus went first (graph teardown)
                    break
                if not isinstance(exc, can.CanError):
                    raise
                self._say(f"recv failed: {exc}")
                time.sleep(self.cfg.loop_period_s)
                msg = None
            if msg is not None:
                self.handle(msg)
            if msg is None or self.clock() >= due:
                self.step()

    def _run_lockstep(self, duration: float | None) -> None:
        """Lockstep: apply each frame as it comes (the bridge's SIM_STEP advances the plant);
        ``duration`` is wall time."""
        end = None if duration is None else time.monotonic() + duration
        while not self._stop.is_set() and (end is None or time.monotonic() < end):
            try:
                msg = self.bus.recv(timeout=0.05)
            except Exception as exc:
                if self._stop.is_set():
                    break
                if not isinstance(exc, can.CanError):
                    raise
                self._say(f"recv failed: {exc}")
                time.sleep(0.05)
                continue
            if msg is not None:
                self.handle(msg)

    def start_thread(self) -> threading.Thread:
        self._stop.clear()
        self._thread = threading.Thread(target=self.run, name="virtual-ecu", daemon=True)
        self._thread.start()
        return self._thread

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def summary(self) -> dict:
        s = self.sim.plant.state
        return {"plant_time_s": round(self.sim.t, 3), "fallen": bool(self.sim.fallen),
                "held": bool(self.sim.held), "x": round(float(s[0]), 3),
                "y": round(float(s[1]), 3), "v": round(float(s[3]), 3),
                "delta": round(float(s[6]), 4), "estop": self.estop,
                "first_steer": self.first_steer, "rejects": self.rejects,
                "steer_cmd_transport": delay_summary(self.cmd_delays),
                "imu_send_lag": delay_summary(self.send_lags), "lockstep": self.lockstep,
                **self.counters}

    def _say(self, text: str) -> None:
        if self.verbose:
            print(f"virtual_ecu: {text}", flush=True)


# ---------------------------------------------------------------------- console script
def run_from_args(args: argparse.Namespace) -> int:
    from bike_model.units import kmh_to_ms

    bus = open_bus(args.interface, args.channel, args.bitrate)
    sim = VirtualEcu.make_sim(track=args.track or None, speed=kmh_to_ms(args.speed_kmh),
                              seed=args.seed, disturbance=not args.no_disturbance,
                              min_hold_s=args.min_hold, **sim_options(args))
    ecu = VirtualEcu(bus, sim, verbose=True, faults=dict(args.fault), wait_for_bridge=True,
                     lockstep=args.lockstep)
    stop = ecu._stop

    def _on_signal(signum, frame):  # noqa: ARG001
        stop.set()

    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    print(f"virtual_ecu: on {args.interface} {args.channel}, track '{args.track}', "
          f"{args.speed_kmh:.1f} km/h, seed {args.seed}, plant {args.plant_model}", flush=True)
    try:
        ecu.run(duration=args.duration)
    finally:
        # one write, newline included: print writes the text and its end separately, and
        # a server thread logging in between split the line (seen in a CI run)
        sys.stdout.write("virtual_ecu summary " + json.dumps(ecu.summary()) + "\n")
        sys.stdout.flush()
        err = close_bus(bus)
        if err is not None:   # the server went first (graph teardown)
            print(f"virtual_ecu: bus shutdown: {err}", flush=True)
    return 0


def main(argv: list[str] | None = None) -> None:
    from .args import ecu_arguments

    p = argparse.ArgumentParser(prog="virtual_ecu", description=__doc__.splitlines()[0])
    ecu_arguments(p)
    args = p.parse_args(argv)
    from bike_common.realtime import RealtimeError, apply_realtime

    try:
        print(f"virtual_ecu: {apply_realtime()}", flush=True)
    except RealtimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    sys.exit(run_from_args(args))


if __name__ == "__main__":
    main()
