"""``plant_node``: the simulated bike on the graph (thin wrapper of :class:`SimPlant`).

Publishes /bike/imu and /bike/joint_states at ``imu_rate_hz``, /bike/gnss at ``gnss_rate_hz``,
/sim/ground_truth at ``imu_rate_hz``, /bike/plant/status at 10 Hz and /diagnostics at 1 Hz;
subscribes /bike/cmd/steer_rate, the speed of /bike/tracking_cmd and /bike/supervisor/status.
The drive speed passes the command gate (:class:`bike_common.command_gate.CommandGate`, on
``time.monotonic()``): at most the supervisor's ``speed_limit``; once a supervisor has been seen
(or with ``require_supervisor``) its status missing for ``supervisor_timeout_s`` (200 ms), or
no speed command for ``speed_timeout_s`` (300 ms) after the first, and the plant acts as
STOPPING on its own: the drive decelerates at ``stop_decel`` (docs/safety.md).
Wall-time mode by default (plant time follows the steady clock); with ``sim_time`` true it
publishes /clock and advances ``real_time_factor`` x faster than the wall. With
``wait_for_start_s`` (``bike run`` sets it) plant time 0 is the first tick after ``~/start``,
which bike run calls once every subscription of the graph has matched: the launcher rolls
the bike from the start pose only then, so the controllers take over at the same place on a
loaded host as on a quiet one (the virtual ECU's clock starts at the bridge's first frame for
the same reason).

With ``lockstep`` true (``bike run --lockstep``, every node on ``use_sim_time``) the plant
is stepped by its answers, as PX4's lockstep SITL is: /clock starts at 1 s (every stamp > 0,
the 10 ms and 100 ms grids on whole stamps) and the plant publishes tick ``i``'s /clock and
samples (encoders and GNSS before the IMU, the batch loop's order), then waits. Tick ``i`` is
answered by the steer command whose ``state_stamp`` is the tick's stamp (or, before the first
steer command, while the launcher holds the bike, by the /bike/state of that stamp: the
estimator is alive); then the plant integrates ``[t_i, t_i + 10 ms)`` with the commands held,
as ``bike sim`` does, and publishes tick ``i + 1``. A ride is then the same on a loaded host
as on a quiet one, and runs as fast as the chain answers. No answer within
``lockstep_timeout_s`` of wall time: the node logs one line naming what it waited for and
which node publishes it, and exits with code 3. Each command is
applied at its arrival (the plant is integrated up to that instant first), and the node
measures the actuation latency: arrival time minus the ``state_stamp`` the command answers
(which the estimator takes from the sensor stamp).
"""

from __future__ import annotations

import json
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, NavSatFix

from bike_common import lockstep as lockstep_grid
from bike_common import msgconv, topics
from bike_common.command_gate import MODE_NAMES, CommandGate, GateConfig
from bike_common.fault_windows import FaultSchedule, FaultWindow
from bike_common.latency import AgeStats, write_trace
from bike_common.node import (
    CONTROL_QOS,
    DEFAULT_PUB_QOS,
    DEFAULT_QOS,
    ERROR,
    LATCHED_QOS,
    OK,
    SENSOR_QOS,
    ParameterError,
    ParamSpec,
    declare_parameters,
    diagnostic_array,
    package_config,
    run_node,
    stamp_to_ns,
    yaml_defaults,
)
from bike_model.params import load_params
from bike_model.plant import PHI, V
from bike_model.sim_plant import SimPlant, SimPlantConfig
from bike_model.track import load_track
from bike_msgs.msg import (
    BikeState,
    MpcStatus,
    PlantStatus,
    SteerRateCommand,
    SupervisorStatus,
    TrackingCommand,
)
from bike_sim.value_faults import ValueFaultConfig, ValueFaults

#: lockstep: /clock (and every stamp) starts at 1 s: every stamp > 0 (0 means "none" in
#: the command messages), the 10 ms ticks and the MPC's 100 ms on whole stamps
LOCKSTEP_T0_NS = 1_000_000_000
#: lockstep: a tick not answered this long (wall) has its samples sent again
LOCKSTEP_RESEND_S = 1.0
#: lockstep: the plant stops this long (plant time) after the MPC's goal or a fall (the bike
#: rides through the goal circle, as it does in real time while the graph stops)
LOCKSTEP_END_S = 2.0
#: lockstep starts when each sample has a reader and each answer a publisher
LOCKSTEP_READERS, LOCKSTEP_WRITERS = lockstep_grid.SAMPLES, lockstep_grid.ANSWERS
#: the status period [s]: a timer in real time, every 10th tick in lockstep
STATUS_PERIOD_S = 0.1
STATUS_PERIOD_NS = 100_000_000
#: on the stand (``stand`` and ``lockstep``: ``bike identify steer-motor --excite``) the
#: excitation answers each tick's joint states with the steer command of that tick; no
#: estimator, MPC or supervisor
LOCKSTEP_STAND_READERS = (topics.JOINT_STATES,)
LOCKSTEP_STAND_WRITERS = (topics.STEER_RATE_CMD,)

PARAMS = (
    ParamSpec("track", "short", "track whose start pose and heading the bike starts at "
              "(built-in name or file)"),
    ParamSpec("speed_kmh", 14.0, "initial (launch) speed [km/h]", 0.0, 40.0),
    ParamSpec("params_file", "", "bike parameter YAML (empty: Table I)"),
    ParamSpec("seed", 0, "seed of the disturbance and sensor noise", 0, 2**31 - 1),
    ParamSpec("disturbance", True, "add the Sec. V-A steer-rate disturbance"),
    ParamSpec("imu_rate_hz", 100.0, "IMU and joint-state rate [Hz]", 50.0, 1000.0),
    ParamSpec("gnss_rate_hz", 10.0, "GNSS rate [Hz]", 1.0, 20.0),
    ParamSpec("gnss_sigma_m", 0.02, "GNSS horizontal noise std [m]", 0.0, 10.0),
    ParamSpec("min_hold_s", 1.0, "the launcher holds the bike at least this long [s]",
              0.0, 60.0),
    ParamSpec("initial_lean_deg", 0.0, "lean given at release [deg]", -20.0, 20.0),
    ParamSpec("stand", False, "the bike on a stand (the paper's Fig. 2 step): at rest, roll "
              "held upright, never released; the steer follows the steer-rate commands "
              "(bike identify steer-motor --excite)"),
    ParamSpec("datum_lat", topics.DEFAULT_DATUM[0], "GNSS datum latitude [deg]", -90.0, 90.0),
    ParamSpec("datum_lon", topics.DEFAULT_DATUM[1], "GNSS datum longitude [deg]",
              -180.0, 180.0),
    ParamSpec("datum_alt", topics.DEFAULT_DATUM[2], "GNSS datum altitude [m]", -1000.0, 9000.0),
    ParamSpec("sim_time", False, "publish /clock and run on simulated time"),
    ParamSpec("imu_first", True, "wall time: publish each tick's IMU sample before its joint "
              "states and GNSS fix (false: joint states and GNSS first, as in batch runs)"),
    ParamSpec("real_time_factor", 1.0, "sim-time speed-up (sim_time only)", 0.1, 20.0),
    ParamSpec("lockstep", False, "lockstep (implies sim_time): the plant publishes /clock and "
              "advances a control tick only once the commands answering the previous one have "
              "arrived (see the module docstring)", read_only=True),
    ParamSpec("lockstep_supervisor", False, "lockstep: a supervisor is in the graph (bike run "
              "sets it): every tick on its 50 ms grid waits for its status from tick 0 on, and "
              "the plant starts once it publishes (false: only once a first status has come)",
              read_only=True),
    ParamSpec("lockstep_autostart", True, "lockstep: start once every sample has a reader and "
              "every answer a publisher (false: on the ~/lockstep_start service, std_srvs/"
              "Trigger, which bike run calls once the whole graph, the recorder included, is "
              "matched)", read_only=True),
    ParamSpec("wait_for_start_s", 0.0, "real time: the plant clock stays at 0 (nothing "
              "published, the bike not yet launched) until ~/start (std_srvs/Trigger) is "
              "called, at most this long [s] (0: start at once). bike run sets it and calls "
              "~/start once every subscription of the graph has matched, so the bike is "
              "released at the same place on a loaded host as on a quiet one",
              0.0, 600.0, read_only=True),
    ParamSpec("lockstep_hold_at_s", -1.0, "lockstep: hold at this ride time [s] (-1: never), "
              "between two answered ticks, until ~/lockstep_resume (std_srvs/Trigger): bike "
              "faults run --lockstep kills a process there", -1.0, 1e6, read_only=True),
    ParamSpec("lockstep_drop", "", "lockstep: the nodes (comma-separated: mpc_node, "
              "supervisor, recorder, estimator_node) no tick waits for after the hold; "
              f"published on {topics.LOCKSTEP_DROPPED} at the resume", read_only=True),
    ParamSpec("lockstep_timeout_s", 10.0, "lockstep: wall time an answer may take before the "
              "ride ends with an error naming the silent node [s]", 0.1, 600.0,
              read_only=True),
    ParamSpec("plant_model", "whipple", "the simulated bike: whipple (default) or pointmass "
              "(Carvallo-Whipple multibody bicycle, docs/whipple.md)", read_only=True),
    ParamSpec("whipple_params", "paper", "Whipple parameter set: paper, benchmark or a YAML "
              "file", read_only=True),
    ParamSpec("mu", 0.7, "tyre-road friction coefficient of the Whipple plant", 0.05, 2.0,
              read_only=True),
    ParamSpec("tyre_model", "adams", "the Whipple plant's tyres: adams (the paper's regularised "
              "Coulomb contact), magic (slip angle and camber) or rigid", read_only=True),
    ParamSpec("steer_model", "motor", "the Whipple plant's steer actuator: motor (torque "
              "limited, friction) or ideal (Eq. 11 imposed)", read_only=True),
    ParamSpec("truth_perturb", 0.0, "the simulated bike drawn within +-F of whipple_params "
              "with the seed", 0.0, 0.49, read_only=True),
    ParamSpec("steer_rate_envelope", 20.0, "commands beyond this |rate| are counted and clamped "
              "[rad/s]", 0.1, 100.0),
    ParamSpec("require_supervisor", False, "act as STOPPING when no supervisor status arrives "
              "(else only once one has been seen)"),
    ParamSpec("supervisor_timeout_s", 0.2, "supervisor status missing this long: own STOPPING "
              "[s]", 0.02, 5.0),
    ParamSpec("speed_timeout_s", 0.3, "no speed command this long (after the first): the drive "
              "decelerates [s]", 0.02, 10.0),
    ParamSpec("stop_decel", 1.0, "deceleration of the own STOPPING [m/s^2]", 0.05, 10.0),
    # fault injection (bike faults run, docs/safety.md): ride time [s] = plant time since the
    # launcher released the bike, -1 = none; a duration of 0 = for good. The physics and the
    # ground truth go on.
    ParamSpec("fault_gnss_loss_at_s", -1.0, "fault injection: no /bike/gnss from this ride "
              "time on [s] (-1: none)", -1.0, 1e6),
    ParamSpec("fault_gnss_loss_s", 0.0, "... for this long [s] (0: for good)", 0.0, 1e6),
    ParamSpec("fault_imu_dropout_at_s", -1.0, "fault injection: no /bike/imu from this ride "
              "time on [s] (-1: none)", -1.0, 1e6),
    ParamSpec("fault_imu_dropout_s", 0.0, "... for this long [s] (0: for good)", 0.0, 1e6),
    ParamSpec("fault_steer_loss_at_s", -1.0, "fault injection: the steer encoder reads NaN "
              "(position and rate) from this ride time on [s] (-1: none)", -1.0, 1e6),
    ParamSpec("fault_steer_loss_s", 0.0, "... for this long [s] (0: for good)", 0.0, 1e6),
    ParamSpec("fault_wheel_loss_at_s", -1.0, "fault injection: the wheel encoder reads NaN "
              "(angle and rate) from this ride time on [s] (-1: none)", -1.0, 1e6),
    ParamSpec("fault_wheel_loss_s", 0.0, "... for this long [s] (0: for good)", 0.0, 1e6),
    ParamSpec("fault_gyro_bias_rad_s", 0.0, "fault injection: a constant gyro bias on every "
              "axis from the start [rad/s] (bike preflight's bias check)", -1.0, 1.0),
    ParamSpec("fault_clock_jump_at_s", -1.0, "fault injection: the plant clock (every stamp "
              "and /clock) steps by fault_clock_jump_s at this ride time [s] (-1: none)",
              -1.0, 1e6),
    ParamSpec("fault_clock_jump_s", 0.0, "... by this much [s] (< 0: backwards)", -1e6, 1e6),
    # value faults (bike_sim.value_faults): the samples keep coming, their values are wrong
    ParamSpec("fault_imu_stuck_at_s", -1.0, "fault injection: the IMU repeats its last values "
              "from this ride time on [s] (-1: none)", -1.0, 1e6),
    ParamSpec("fault_imu_stuck_s", 0.0, "... for this long [s] (0: for good)", 0.0, 1e6),
    ParamSpec("fault_gyro_step_at_s", -1.0, "fault injection: a gyro bias step on every axis "
              "from this ride time on, for good [s] (-1: none)", -1.0, 1e6),
    ParamSpec("fault_gyro_step_rad_s", 0.0, "... of this much [rad/s]", -1.0, 1.0),
    ParamSpec("fault_gnss_jump_at_s", -1.0, "fault injection: the GNSS fixes lie "
              "fault_gnss_jump_m east from this ride time on [s] (-1: none)", -1.0, 1e6),
    ParamSpec("fault_gnss_jump_s", 0.0, "... for this long [s] (less than the GNSS period: "
              "one fix)", 0.0, 1e6),
    ParamSpec("fault_gnss_jump_m", 0.0, "... by this much [m]", -1e4, 1e4),
    ParamSpec("fault_gnss_drift_at_s", -1.0, "fault injection: the GNSS fixes drift east from "
              "this ride time on, for good [s] (-1: none)", -1.0, 1e6),
    ParamSpec("fault_gnss_drift_m_s", 0.0, "... at this speed [m/s]", -100.0, 100.0),
    ParamSpec("fault_wheel_stuck_at_s", -1.0, "fault injection: the wheel encoder repeats its "
              "last angle and rate from this ride time on [s] (-1: none)", -1.0, 1e6),
    ParamSpec("fault_wheel_stuck_s", 0.0, "... for this long [s] (0: for good)", 0.0, 1e6),
    ParamSpec("fault_steer_offset_at_s", -1.0, "fault injection: the steer encoder reads "
              "fault_steer_offset_rad more from this ride time on, for good [s] (-1: none)",
              -1.0, 1e6),
    ParamSpec("fault_steer_offset_rad", 0.0, "... this much [rad]", -1.0, 1.0),
)


def _plant_spec(p: dict):
    """The plant's :class:`PlantSpec`; an unknown plant model, Whipple parameter set, tyre or
    steer model is refused at start (exit 2)."""
    from bike_model.plants import PlantSpec

    try:
        return PlantSpec(model=p["plant_model"], whipple=p["whipple_params"], mu=p["mu"],
                         tyre=p["tyre_model"], steer=p["steer_model"],
                         truth_perturb=p["truth_perturb"]).check()
    except ValueError as exc:
        raise ParameterError(f"parameter 'plant_model'/'whipple_params'/'tyre_model'/"
                             f"'steer_model' refused: {exc}") from None


class PlantNode(Node):
    def __init__(self):
        super().__init__("plant_node")
        p = declare_parameters(self, PARAMS, yaml_defaults(package_config("bike_sim",
                                                                          "plant.yaml"),
                                                           "plant_node"), read_only=True)
        if p["lockstep"]:
            p["sim_time"] = True   # the plant publishes /clock
        self.p = p
        params = load_params(p["params_file"]) if p["params_file"] else None
        spec = _plant_spec(p)
        track = load_track(p["track"])
        x0 = (float(track.xy[0, 0]), float(track.xy[0, 1]), float(track.psi[0]))
        cfg = SimPlantConfig(seed=p["seed"], disturbance=p["disturbance"],
                             imu_rate_hz=p["imu_rate_hz"], gnss_rate_hz=p["gnss_rate_hz"],
                             gnss_sigma_m=p["gnss_sigma_m"], min_hold_s=p["min_hold_s"],
                             initial_lean_rad=math.radians(p["initial_lean_deg"]),
                             sensor_kwargs={"gyro_bias": (p["fault_gyro_bias_rad_s"],) * 3,
                                            "datum": (p["datum_lat"], p["datum_lon"],
                                                      p["datum_alt"])},
                             plant_model=spec.model, whipple_params=spec.whipple, mu=spec.mu,
                             tyre=spec.tyre, steer=spec.steer,
                             truth_perturb=spec.truth_perturb, stand=p["stand"])
        self.sim = SimPlant(params, cfg, x0=x0, v0=p["speed_kmh"] / 3.6)
        self.gyro_var = self.sim.sensors.gyro_noise_std ** 2
        self.accel_var = self.sim.sensors.accel_noise_std ** 2

        self.pub_imu = self.create_publisher(Imu, topics.IMU, SENSOR_QOS)
        self.pub_joints = self.create_publisher(JointState, topics.JOINT_STATES, SENSOR_QOS)
        self.pub_gnss = self.create_publisher(NavSatFix, topics.GNSS, SENSOR_QOS)
        self.pub_truth = self.create_publisher(BikeState, topics.GROUND_TRUTH, DEFAULT_PUB_QOS)
        self.pub_status = self.create_publisher(PlantStatus, topics.PLANT_STATUS, DEFAULT_PUB_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, DEFAULT_PUB_QOS)
        self.pub_clock = (self.create_publisher(Clock, topics.CLOCK, DEFAULT_PUB_QOS)
                          if p["sim_time"] else None)
        self.create_subscription(SteerRateCommand, topics.STEER_RATE_CMD, self.on_steer,
                                 CONTROL_QOS)
        self.create_subscription(TrackingCommand, topics.TRACKING_CMD, self.on_tracking,
                                 CONTROL_QOS)
        self.create_subscription(SupervisorStatus, topics.SUPERVISOR_STATUS, self.on_supervisor,
                                 DEFAULT_QOS)
        self.gate = CommandGate(GateConfig(status_timeout_s=p["supervisor_timeout_s"],
                                           speed_timeout_s=p["speed_timeout_s"],
                                           decel_m_s2=p["stop_decel"],
                                           require_supervisor=p["require_supervisor"]),
                                now=0.0 if p["lockstep"] else time.monotonic())
        self._gate_reason = ""
        # sensor faults drop samples ("imu", "gnss") or make them NaN ("steer", "wheel");
        # "clock" steps the stamps once (bike_common.fault_windows, docs/safety.md)
        self.faults = FaultSchedule({
            "imu": FaultWindow(p["fault_imu_dropout_at_s"], p["fault_imu_dropout_s"]),
            "gnss": FaultWindow(p["fault_gnss_loss_at_s"], p["fault_gnss_loss_s"]),
            "steer": FaultWindow(p["fault_steer_loss_at_s"], p["fault_steer_loss_s"]),
            "wheel": FaultWindow(p["fault_wheel_loss_at_s"], p["fault_wheel_loss_s"]),
            "clock": FaultWindow(p["fault_clock_jump_at_s"], 0.0),
            "imu_stuck": FaultWindow(p["fault_imu_stuck_at_s"], p["fault_imu_stuck_s"]),
            "gyro_step": FaultWindow(p["fault_gyro_step_at_s"], 0.0),
            "gnss_jump": FaultWindow(p["fault_gnss_jump_at_s"], p["fault_gnss_jump_s"]),
            "gnss_drift": FaultWindow(p["fault_gnss_drift_at_s"], 0.0),
            "wheel_stuck": FaultWindow(p["fault_wheel_stuck_at_s"], p["fault_wheel_stuck_s"]),
            "steer_offset": FaultWindow(p["fault_steer_offset_at_s"], 0.0)},
            on_start=self._fault_log)
        self.values = ValueFaults(self.faults, ValueFaultConfig(
            gyro_step_rad_s=p["fault_gyro_step_rad_s"], gnss_jump_m=p["fault_gnss_jump_m"],
            gnss_drift_m_s=p["fault_gnss_drift_m_s"],
            steer_offset_rad=p["fault_steer_offset_rad"]))
        self.clock_jump_ns = 0   # added to every stamp once the clock fault has applied

        self.commands = 0
        self.rejected = 0
        self.clamped = 0
        self.latencies = AgeStats()     # actuation latency (first 10 skipped), ms
        self.publish_lag = AgeStats()   # IMU sample time -> its publish (plant clock), ms
        self.publish_done = AgeStats()  # ... -> that publish call returned, ms
        # what the actuator sees: |arrival period of the balance commands - sensor period|, ms
        self.arrival_jitter = AgeStats()
        self._last_arrival_ns: int | None = None
        # the plant's own timer: |tick-to-tick interval - period|, ms (wall time; the sensor
        # stamps follow the tick, so this is part of the command period jitter downstream)
        self.tick_jitter = AgeStats()
        self._last_tick: float | None = None
        self.last_latency = 0.0
        self.fall_reported = False
        # the longest time one publish call took, per topic [ms], and the calls over 5 ms: a
        # reliable writer can block in publish while a reader has not acknowledged
        self.publish_max_ms: dict = {}   # publisher -> ms
        # topic names now: at shutdown the context may be gone, and the lookup is a C call
        self._topic_names = {pub: pub.topic_name for pub in self.publishers}
        self.publish_slow = 0
        # time base: plant t = 0 at start; wall mode follows the steady clock
        self.t0_ns = self.get_clock().now().nanoseconds
        self.wall0 = time.monotonic()
        self.sim_t = 0.0
        period = 1.0 / p["imu_rate_hz"]
        if p["lockstep"]:
            self.t0_ns = LOCKSTEP_T0_NS
        if p["sim_time"]:
            period /= p["real_time_factor"]
        self.tick_period = 1.0 / p["imu_rate_hz"]
        #: monotonic start of the wait for ~/start (None: not waiting)
        self._waiting = (time.monotonic() if p["wait_for_start_s"] > 0 and not p["lockstep"]
                         else None)
        self._start_requested = False
        if self._waiting is not None:
            from std_srvs.srv import Trigger

            self.create_service(Trigger, "~/start", self._on_start)
        self.lockstep = None
        if p["lockstep"]:
            from bike_common.lockstep import Lockstep

            self.lockstep = Lockstep(p["lockstep_timeout_s"])
            self._drop = tuple(n.strip() for n in p["lockstep_drop"].split(",") if n.strip())
            try:
                Lockstep(1.0).drop(self._drop)
            except ValueError as exc:
                raise ParameterError(f"parameter 'lockstep_drop' refused: {exc}") from None
            self._held = False        # holding at lockstep_hold_at_s until ~/lockstep_resume
            self._hold_done = p["lockstep_hold_at_s"] < 0.0
            if not self._hold_done:
                from std_msgs.msg import String
                from std_srvs.srv import Trigger

                self._dropped_msg = String
                self.pub_dropped = self.create_publisher(String, topics.LOCKSTEP_DROPPED,
                                                         LATCHED_QOS)
                self.create_service(Trigger, "~/lockstep_resume", self._on_lockstep_resume)
            self.create_subscription(BikeState, topics.STATE, self.on_state, CONTROL_QOS)
            self.create_subscription(MpcStatus, topics.MPC_STATUS, self.on_mpc_status,
                                     DEFAULT_QOS)
            self.create_timer(0.05, self.on_lockstep_watchdog)   # wall clock (this node's)
            self._exit_code = 0
            self._started = False
            self._end_at: float | None = None   # plant time the lockstep ride stops at
            # a supervisor answers (else no tick waits for one); one the graph says is there
            # answers from tick 0 on (waiting only once a first status had come left the
            # first ones to their arrival)
            self._sup_seen = bool(p["lockstep_supervisor"])
            self._tick_events: list = []   # the samples of the tick waited for
            self._resent_at = 0.0
            self.resent = 0
            self._ended = False
            # the first tick once the graph is up: its /clock and samples at t = 0
            self._first = None
            if p["lockstep_autostart"]:
                self._first = self.create_timer(0.1, self._lockstep_start)
            else:
                from std_srvs.srv import Trigger

                self.create_service(Trigger, "~/lockstep_start", self._on_lockstep_start)
        else:
            self.create_timer(period, self.on_tick)
            self.create_timer(STATUS_PERIOD_S, self.on_status)
        self.create_timer(1.0, self.on_diag)
        self.get_logger().info(
            f"plant on track '{track.name}' at {p['speed_kmh']:.1f} km/h, seed {p['seed']}, "
            f"{'sim' if p['sim_time'] else 'wall'} time; " + (
                "on the stand (at rest, roll held; the steer follows the commands)"
                if p["stand"] else "held by the launcher until the first steer command"))

    # ------------------------------------------------------------------ time
    def plant_now(self) -> float:
        if self.p["sim_time"]:
            return self.sim_t
        return time.monotonic() - self.wall0

    def _gate_now(self) -> float:
        """The command gate's clock: plant time in lockstep, else the monotonic clock."""
        return self.sim_t if self.p["lockstep"] else time.monotonic()

    def _ns(self, t: float) -> int:
        return self.t0_ns + self.clock_jump_ns + int(round(t * 1e9))

    def stamp(self, t: float):
        return Time(nanoseconds=self._ns(t)).to_msg()

    # ------------------------------------------------------------------ lockstep
    def _lockstep_missing(self) -> list[str]:
        readers, writers = ((LOCKSTEP_STAND_READERS, LOCKSTEP_STAND_WRITERS) if self.p["stand"]
                            else (LOCKSTEP_READERS, LOCKSTEP_WRITERS
                                  + ((topics.SUPERVISOR_STATUS,)
                                     if self.p["lockstep_supervisor"] else ())))
        return lockstep_grid.missing_peers(readers, writers, self.count_subscribers,
                                           self.count_publishers)

    def _on_lockstep_start(self, request, response):
        started = self._started
        response.success, response.message = lockstep_grid.start_reply(
            started, self._lockstep_missing())
        if response.success and not started:
            self._lockstep_start()
        return response

    def _lockstep_start(self) -> None:
        """Start once every answer has a publisher and every sample a reader."""
        if self._lockstep_missing() or self._started:
            return
        self._started = True
        if self._first is not None:
            self._first.cancel()   # cancelled, not destroyed: the lean executor keeps it
        self.get_logger().info("lockstep: the graph is up; tick 0")
        if not self._lockstep_publish():
            self._lockstep_step()

    def _lockstep_publish(self) -> bool:
        """Publish the current tick (its /clock, then its samples) and wait for its answer;
        False when the tick has no IMU sample (an IMU fault): no state answers it, so nothing
        does, and the plant goes on with the commands it holds (as a real-time plant does
        while no command comes)."""
        clk = Clock()
        clk.clock = self.stamp(self.sim_t)
        self.pub_clock.publish(clk)
        self.apply_gate()
        events = self.sim.advance_to(self.sim_t, exact=False, imu_first=False)
        self._tick_events, self._resent_at = events, time.monotonic()
        ns = self._ns(self.sim_t)
        if int(round(self.sim_t * 1e9)) % STATUS_PERIOD_NS == 0:
            # on plant time (a wall-clock timer would space them by the graph's pace, and the
            # supervisor, whose ages are plant time, would find the plant lost at > 5x)
            self.on_status()
        stand = self.p["stand"]
        self.lockstep.wait_for(ns, by_command=self.sim.release_requested or stand,
                               wall=time.monotonic(),
                               mpc=not stand and lockstep_grid.on_mpc_grid(ns),
                               supervisor=(self._sup_seen
                                           and lockstep_grid.on_supervisor_grid(ns)))
        if self.publish_events(events):
            return True
        self.lockstep.unanswerable()
        return False

    def _lockstep_step(self, advance: bool = True) -> None:
        """The tick is answered: integrate it with the commands held, publish the next (until
        ``LOCKSTEP_END_S`` after the goal or a fall: then the plant stands still, as the batch
        loop ends there, and the orchestrator stops the graph). Ticks without an IMU sample
        follow at once, up to the next that waits for its answer."""
        while True:
            if self._end_at is not None and self.sim_t >= self._end_at - 1e-9:
                if not self._ended:
                    self._ended = True
                    self.get_logger().info(f"lockstep: the ride has ended; the plant stops "
                                           f"at t = {self.sim_t:.2f} s")
                return
            if advance:
                self.sim_t += self.tick_period
            advance = True
            if self._hold_due():
                return
            waits = self._lockstep_publish()
            if self._report_fall(""):
                self._end(self.sim_t)
            if waits:
                return

    def _hold_due(self) -> bool:
        """At ``lockstep_hold_at_s`` of ride time (the sensor faults' clock): hold before
        publishing the next tick, every tick before it answered, and say so in a status."""
        if self._hold_done or self._held:
            return self._held
        rt = self.faults.ride_time(self.sim.t, self.sim.held)
        if rt is None or rt < self.p["lockstep_hold_at_s"] - 1e-9:
            return False
        self._held = True
        self.get_logger().warn(f"lockstep: holding at ride time {rt:.2f} s (plant time "
                               f"{self.sim.t:.2f} s) until ~/lockstep_resume")
        self.on_status()
        return True

    def _on_lockstep_resume(self, request, response):
        if not self._held:
            # resumed before: a repeated call (its first answer lost) succeeds as the first did
            response.success = self._hold_done
            response.message = "resumed before" if self._hold_done else "not holding"
            return response
        self._held, self._hold_done = False, True
        self.lockstep.drop(self._drop)
        msg = self._dropped_msg()
        msg.data = ",".join(self._drop)
        self.pub_dropped.publish(msg)
        self.get_logger().warn("lockstep: resumed" + (f"; no tick waits for {msg.data} any more"
                                                      if self._drop else ""))
        response.success, response.message = True, f"resumed; dropped: {msg.data or 'none'}"
        self._lockstep_step(advance=False)
        return response

    def _end(self, t: float) -> None:
        if self._end_at is None:
            self._end_at = t + LOCKSTEP_END_S

    def on_state(self, msg: BikeState) -> None:
        if self.lockstep.on_state(stamp_to_ns(msg.header.stamp)):
            self._lockstep_step()

    def on_mpc_status(self, msg: MpcStatus) -> None:
        if msg.status == MpcStatus.STATUS_GOAL:
            self._end(self.sim_t)
        if self.lockstep.on_mpc_status(stamp_to_ns(msg.header.stamp),
                                       lockstep_grid.mpc_commands(msg.status)):
            self._lockstep_step()

    def on_lockstep_watchdog(self) -> None:
        now = time.monotonic()
        if (self.lockstep.stamp_ns is not None and self._tick_events
                and now - self._resent_at > LOCKSTEP_RESEND_S):
            # the samples go best effort (the sensor QoS): one lost to a stalled reader is
            # sent again, with its stamp (the readers fuse a tick once)
            self._resent_at = now
            self.resent += 1
            self.get_logger().warn(f"lockstep: tick {self.sim_t:.2f} s not answered after "
                                   f"{LOCKSTEP_RESEND_S:g} s: its samples sent again",
                                   throttle_duration_sec=5.0)
            self.publish_events(self._tick_events)
        why = self.lockstep.overdue(now)
        if why and not self._exit_code:
            self._exit_code = 3
            self.get_logger().fatal(f"lockstep: {why} at plant time {self.sim_t:.2f} s; "
                                    "ending the ride")
            raise SystemExit(3)

    # ------------------------------------------------------------------ callbacks
    def _graph_up(self) -> bool:
        """Real time with ``wait_for_start_s``: True once ~/start was called (or the wait is
        over); the plant clock then starts at 0 on this tick."""
        if self._waiting is None:
            return True
        waited = time.monotonic() - self._waiting
        if not self._start_requested and waited < self.p["wait_for_start_s"]:
            return False
        if self._start_requested:
            self.get_logger().info(f"started after {waited:.2f} s (~/start): plant time 0")
        else:
            self.get_logger().warn(f"~/start not called within {waited:.1f} s: plant time 0")
        self._waiting = None
        self.t0_ns = self.get_clock().now().nanoseconds
        self.wall0 = time.monotonic()
        return True

    def _on_start(self, request, response):
        response.success = True   # idempotent: a repeated call (a lost reply) also succeeds
        response.message = ("plant time 0 at the next tick" if self._waiting is not None
                            and not self._start_requested else "already started")
        self._start_requested = True
        return response

    def on_tick(self) -> None:
        if not self._graph_up():
            return
        if self.p["sim_time"]:
            self.sim_t += self.tick_period
            clk = Clock()
            clk.clock = self.stamp(self.sim_t)
            self.pub_clock.publish(clk)
        else:
            now = self.plant_now()
            if self._last_tick is not None and not self.sim.held:
                self.tick_jitter.add(abs(now - self._last_tick - self.tick_period) * 1e3,
                                     self._ns(now))
            self._last_tick = now
        self.apply_gate()
        self.advance(None if self.p["sim_time"] else now)
        self._report_fall("; the plant stopped")

    def _report_fall(self, then: str) -> bool:
        """Log the fall once; True the first time."""
        if not self.sim.fallen or self.fall_reported:
            return False
        self.fall_reported = True
        self.get_logger().error(
            f"FALL at t = {self.sim.t:.2f} s ({self.sim.plant.fall_reason or 'lean'}): "
            f"|phi| = {math.degrees(abs(self.sim.plant.state[PHI])):.1f} deg{then}")
        return True

    def advance(self, now: float | None = None) -> None:
        """Integrate to ``now`` (default: the plant clock now) and publish the samples that fell
        due; in wall time the sensors are read at this instant (SimPlant.advance_to, exact)."""
        self.publish_events(self.sim.advance_to(self.plant_now() if now is None else now,
                                                exact=not self.p["sim_time"],
                                                imu_first=self.p["imu_first"]))

    def _publish(self, pub, msg) -> None:
        t0 = time.perf_counter()
        pub.publish(msg)
        ms = (time.perf_counter() - t0) * 1e3
        if ms > self.publish_max_ms.get(pub, 0.0):   # keyed by publisher: no name lookup here
            self.publish_max_ms[pub] = ms
        if ms > 5.0:
            self.publish_slow += 1

    def publish_events(self, events) -> int:
        """Publish the samples of ``events`` (the faults applied); the IMU samples published."""
        faults, held = self.faults, self.sim.held
        n_imu = 0
        for ev in events:
            if not self.clock_jump_ns and faults.active("clock", ev.t, held):
                self.clock_jump_ns = int(round(self.p["fault_clock_jump_s"] * 1e9))
            ns = self._ns(ev.t)
            st = Time(nanoseconds=ns).to_msg()
            if ev.kind in ("imu", "gnss") and faults.active(ev.kind, ev.t, held):
                if ev.kind == "imu":   # the truth goes on: the physics is not the fault
                    self._publish(self.pub_truth, msgconv.state_msg(
                        st, self.sim.plant.state, self.sim.plant.v_dot, self.sim.fallen))
                continue
            if ev.kind == "imu":
                ride = not held  # the ride: after the launcher's release
                if ride:
                    self.publish_lag.add((self.plant_now() - ev.t) * 1e3, ns)
                gyro, accel = self.values.imu(ev.t, held, ev.data.gyro, ev.data.accel)
                self._publish(self.pub_imu, msgconv.imu_msg(st, gyro, accel,
                                                            self.gyro_var, self.accel_var))
                n_imu += 1
                if ride:
                    self.publish_done.add((self.plant_now() - ev.t) * 1e3, ns)
                self._publish(self.pub_truth, msgconv.state_msg(
                    st, self.sim.plant.state, self.sim.plant.v_dot, self.sim.fallen))
            elif ev.kind == "joints":
                d = ev.data
                steer, steer_rate = d["steer"], d["steer_rate"]
                if faults.active("steer", ev.t, held):   # a failed encoder reads NaN
                    steer = steer_rate = math.nan
                wheel_angle, wheel_rate = d["wheel_angle"], d["wheel_rate"]
                if faults.active("wheel", ev.t, held):
                    wheel_angle = wheel_rate = math.nan
                steer, steer_rate, wheel_angle, wheel_rate = self.values.joints(
                    ev.t, held, steer, steer_rate, wheel_angle, wheel_rate)
                self._publish(self.pub_joints, msgconv.joint_msg(
                    st, steer, steer_rate, wheel_angle, wheel_rate))
            elif ev.kind == "gnss":
                lat, lon = self.values.gnss(ev.t, held, ev.data.lat, ev.data.lon)
                self._publish(self.pub_gnss, msgconv.gnss_msg(st, lat, lon,
                                                              ev.data.alt, ev.data.cov_enu))
        return n_imu

    def _fault_log(self, name: str, t: float, w) -> None:
        p = self.p
        what = {"imu": "no /bike/imu", "gnss": "no /bike/gnss",
                "steer": "the steer encoder reads NaN", "wheel": "the wheel encoder reads NaN",
                "clock": f"the plant clock steps by {p['fault_clock_jump_s']:+g} s",
                "imu_stuck": "the IMU repeats its last values",
                "gyro_step": f"the gyro reads {p['fault_gyro_step_rad_s']:+g} rad/s more",
                "gnss_jump": f"the GNSS fixes lie {p['fault_gnss_jump_m']:g} m east",
                "gnss_drift": f"the GNSS fixes drift east at {p['fault_gnss_drift_m_s']:g} m/s",
                "wheel_stuck": "the wheel encoder repeats its last values",
                "steer_offset": f"the steer encoder reads {p['fault_steer_offset_rad']:+g} rad "
                                "more"}[name]
        span = "" if name == "clock" else (f" for {w.duration:g} s" if w.duration
                                           else " from now on")
        self.get_logger().warn(f"FAULT injected at ride time {t:.2f} s: {what}{span}")

    def on_steer(self, msg: SteerRateCommand) -> None:
        self.commands += 1
        rate = msg.steer_rate
        if not math.isfinite(rate):
            self.rejected += 1
            self.get_logger().warn("steer command with NaN/Inf rejected", throttle_duration_sec=1)
            # the motor keeps the last good command; in lockstep the refused one still answers
            # its tick (the node did answer: what it sent is unusable)
            if self.lockstep is not None and self.lockstep.on_command(
                    stamp_to_ns(msg.state_stamp)):
                self._lockstep_step()
            return
        env = self.p["steer_rate_envelope"]
        if abs(rate) > env:
            self.clamped += 1
            rate = math.copysign(env, rate)
        if not msg.enable:
            rate = 0.0
        state_ns = stamp_to_ns(msg.state_stamp)
        if self.lockstep is not None:
            # held until the tick it answers is integrated (the batch loop's zero-order hold)
            self.sim.command(steer_rate=rate)
            self.latencies.add(0.0, state_ns)
            if self.lockstep.on_command(state_ns):
                self._lockstep_step()
            return
        # apply at arrival: integrate up to now with the previous command first
        self.advance()
        self.sim.command(steer_rate=rate)
        if state_ns > 0:
            now_ns = self.t0_ns + int(self.plant_now() * 1e9)
            self.last_latency = (now_ns - state_ns) * 1e-9
            self.latencies.add(self.last_latency * 1e3, state_ns)
            if self._last_arrival_ns is not None:
                self.arrival_jitter.add(abs((now_ns - self._last_arrival_ns) * 1e-6
                                            - self.tick_period * 1e3))
            self._last_arrival_ns = now_ns

    def on_tracking(self, msg: TrackingCommand) -> None:
        if not math.isfinite(msg.speed) or msg.speed < 0.0:
            self.rejected += 1
            self.get_logger().warn("tracking command with a bad speed rejected",
                                   throttle_duration_sec=1)
        else:
            self.gate.on_speed(msg.speed, self._gate_now())
            self.apply_gate()
        if self.lockstep is not None and self.lockstep.on_tracking(stamp_to_ns(msg.state_stamp)):
            self._lockstep_step()

    def on_supervisor(self, msg: SupervisorStatus) -> None:
        if self.lockstep is not None:
            self._sup_seen = True
            if self.lockstep.on_supervisor(stamp_to_ns(msg.header.stamp)):
                self.on_supervisor_status(msg)
                self._lockstep_step()
                return
        self.on_supervisor_status(msg)

    def on_supervisor_status(self, msg: SupervisorStatus) -> None:
        if not self.gate.on_status(msg.mode, msg.speed_limit, msg.lean_setpoint_limit,
                                   self._gate_now(), msg.session, msg.arm_seq):
            self.get_logger().warn("supervisor status with a bad mode or limit, or of another "
                                   "supervisor session, rejected", throttle_duration_sec=1)

    def apply_gate(self) -> None:
        """The drive speed through the command gate (see the module docstring); not while
        the launcher holds the bike (the rig keeps its speed; a gap of the supervisor's
        status during start-up must not slow the launch)."""
        if self.sim.held:
            return
        v = self.gate.speed(self._gate_now(), fallback=self.sim.speed_cmd)
        if v is not None:
            self.sim.command(speed=v)
        if self.gate.reason != self._gate_reason:
            self._gate_reason = self.gate.reason
            if self.gate.reason:
                self.get_logger().error(f"acting as STOPPING on its own ({self.gate.reason}): "
                                        f"the drive decelerates at {self.p['stop_decel']:g} "
                                        "m/s^2")
            else:
                self.get_logger().info("speed commands and supervisor status fresh again")

    def on_status(self) -> None:
        m = PlantStatus()
        m.header.stamp = self.stamp(self.sim.t)
        m.fallen = self.sim.fallen
        m.held = self.sim.held
        m.sim_time = self.sim.t
        m.distance = self.sim.plant.distance
        m.actuation_latency = self.last_latency
        m.commands_received = self.commands
        m.commands_rejected = self.rejected + self.clamped
        m.commands_refused = self.rejected
        m.lockstep_held = bool(self.lockstep is not None and self._held)
        take = getattr(self.sim.plant, "take_friction_window", None)   # the Whipple plant's
        fu = take() if take is not None else {"rear": math.nan, "front": math.nan}
        m.friction_use_rear, m.friction_use_front = float(fu["rear"]), float(fu["front"])
        m.fall_reason = (self.sim.plant.fall_reason or "lean") if self.sim.fallen else ""
        self._publish(self.pub_status, m)

    def on_diag(self) -> None:
        level = ERROR if self.sim.fallen else OK
        msg = "fallen" if self.sim.fallen else ("held by launcher" if self.sim.held else "riding")
        s = self.sim.plant.state
        self._publish(self.pub_diag, diagnostic_array(self, level, msg, {
            "t": f"{self.sim.t:.2f}", "v": f"{s[V]:.2f}", "commands": self.commands,
            "rejected": self.rejected, "clamped": self.clamped,
            "gate": self.gate.reason or (MODE_NAMES[self.gate.mode] if self.gate.mode
                                         is not None else "no supervisor"),
            "speed_cmd": f"{self.sim.speed_cmd:.3f}",
            "latency": json.dumps(self.latencies.summary())}))

    def on_shutdown(self) -> None:
        summary = {"plant_time_s": round(self.sim.t, 3), "fallen": self.sim.fallen,
                   "commands": self.commands, "rejected": self.rejected,
                   "clamped": self.clamped, "own_stops": self.gate.own_stops,
                   "fault_dropped": self.faults.counts,
                   "gate_rejected": self.gate.rejected,
                   "gate_foreign": self.gate.foreign, "gate_unarmed": self.gate.unarmed,
                   "imu_publish_lag": self.publish_lag.summary(),
                   "imu_publish_done": self.publish_done.summary(),
                   "actuation_latency": self.latencies.summary(),
                   "command_arrival_jitter": self.arrival_jitter.summary(),
                   "tick_jitter": self.tick_jitter.summary(),
                   "publish_max_ms": {self._topic_names[pub]: round(ms, 3)
                                      for pub, ms in self.publish_max_ms.items()},
                   "publish_over_5ms": self.publish_slow}
        plant = self.sim.plant
        wheels = getattr(plant, "friction_use", None)   # the Whipple plant's tyres
        if isinstance(wheels, dict) and wheels:
            summary["friction_use"] = round(max(wheels.values()), 4)
            summary["tyres"] = plant.tyre_report
            summary["fall_reason"] = getattr(plant, "fall_reason", None)
            summary.update(plant.steer_report)
        if self.lockstep is not None:
            ls = self.lockstep
            summary["lockstep"] = {"ticks": ls.ticks,
                                   "resent": self.resent,
                                   "late_answers": ls.late, "unanswered": ls.unanswered,
                                   "max_wait_s": round(ls.max_wait_s, 3),
                                   "wall_s": round(time.monotonic() - self.wall0, 3)}
        print("plant_node summary " + json.dumps(summary), flush=True)
        write_trace("plant_node", {"tick_jitter": self.tick_jitter,
                                   "imu_publish_lag": self.publish_lag,
                                   "imu_publish_done": self.publish_done,
                                   "actuation_latency": self.latencies})


def main(args=None):
    sys.exit(run_node(PlantNode, args))


if __name__ == "__main__":
    main()
