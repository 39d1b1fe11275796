"""``estimator_node``: the EKF core (:class:`bike_estimation.BikeEstimator`) on the graph.

Subscribes /bike/imu, /bike/joint_states, /bike/gnss (SENSOR_QOS), optionally
/bike/cmd/steer_rate and /bike/tracking_cmd (process-model inputs, CONTROL_QOS) and the latched
/bike/reference_path (start heading); publishes /bike/state (BikeState, CONTROL_QOS) right after
every IMU sample, stamped with that sample's stamp, and /diagnostics at 1 Hz.

The node only converts messages, checks stamps and structure, decides when the estimate is
initialised and publishes; filtering, NaN rejection, gating and out-of-order handling are the
core's. See docs/estimation.md, section "Node".

Why over 300 lines: about 40 declared parameters (the filter's whole configuration), stamp and
structure checks per message type with their counters, the IMU-timeout watchdog, the latency
trace and the diagnostics; the filter is :mod:`bike_estimation.ekf`, when the estimate becomes
valid and from what is :mod:`bike_estimation.initialisation`.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections import deque

import numpy as np
import pymap3d
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Path
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState, NavSatFix, NavSatStatus

from bike_common import lockstep as lockstep_grid
from bike_common import topics
from bike_common.latency import AgeStats, write_trace
from bike_common.node import (
    CONTROL_PUB_QOS,
    CONTROL_QOS,
    DEFAULT_PUB_QOS,
    ERROR,
    LATCHED_QOS,
    OK,
    SENSOR_QOS,
    WARN,
    NanFault,
    ParameterError,
    ParamSpec,
    declare_parameters,
    diagnostic_array,
    package_config,
    run_node,
    stamp_to_ns,
    yaml_defaults,
)
from bike_estimation.config import ConfigError, EstimatorConfig
from bike_estimation.ekf import BikeEstimator
from bike_estimation.initialisation import (
    InitSigmas,
    heading_prior,
    implausible,
    initial_state,
    path_rows,
)
from bike_estimation.model import PHI, PSI
from bike_estimation.timebase import TimeBase
from bike_msgs.msg import BikeState, MpcStatus, SteerRateCommand, TrackingCommand

NODE_NAME = "estimator_node"
SENSOR_NAMES = ("imu", "steer", "wheel", "gnss")
_D = EstimatorConfig()

PARAMS = (
    ParamSpec("setup", "paper", "the controller setup whose estimator section and nominal bike "
              "are this node's defaults (over config/estimator_node.yaml): paper, "
              "paper-literal, improved or a setup YAML file"),
    ParamSpec("params_file", "", "bike parameter YAML (empty: Table I)"),
    ParamSpec("datum_lat", topics.DEFAULT_DATUM[0], "GNSS datum latitude [deg] (map origin)",
              -90.0, 90.0),
    ParamSpec("datum_lon", topics.DEFAULT_DATUM[1], "GNSS datum longitude [deg]",
              -180.0, 180.0),
    ParamSpec("datum_alt", topics.DEFAULT_DATUM[2], "GNSS datum altitude [m]", -1000.0, 9000.0),
    ParamSpec("wheel_radius", topics.WHEEL_RADIUS_M,
              "rear wheel radius [m]: speed = rear_wheel velocity * radius", 0.05, 2.0),
    # measurement noise (sigma)
    ParamSpec("gyro_sigma", _D.gyro_sigma, "gyro noise std [rad/s]", 1e-6, 10.0),
    ParamSpec("accel_sigma", _D.accel_sigma, "accelerometer noise std [m/s^2]", 1e-6, 100.0),
    ParamSpec("accel_x_unknown_vdot_sigma", _D.accel_x_unknown_vdot_sigma,
              "extra std on accel x without a speed command [m/s^2]", 1e-6, 100.0),
    ParamSpec("steer_sigma", _D.steer_sigma, "steer encoder noise std [rad]", 1e-7, 1.0),
    ParamSpec("wheel_sigma", _D.wheel_sigma, "wheel speed noise std [m/s]", 1e-6, 10.0),
    ParamSpec("gnss_sigma_m", _D.gnss_sigma_m, "GNSS std when a fix has no covariance [m]",
              1e-4, 100.0),
    ParamSpec("gnss_min_sigma_m", _D.gnss_min_sigma_m,
              "GNSS std added in quadrature to a message covariance [m]", 1e-6, 10.0),
    # process noise (PSD)
    ParamSpec("steer_disturbance_psd", _D.steer_disturbance_psd,
              "PSD of the steer-rate command disturbance [(rad/s)^2 s]", 1e-9, 100.0),
    ParamSpec("q_steer_rate_free", _D.q_steer_rate_free,
              "steer-rate random walk PSD without commands [(rad/s^2)^2 s]", 1e-6, 1e6),
    ParamSpec("q_phi_ddot", _D.q_phi_ddot, "lean-acceleration model error PSD", 1e-12, 1e3),
    ParamSpec("q_psi", _D.q_psi, "heading-rate model error PSD [rad^2/s]", 1e-15, 1.0),
    ParamSpec("q_v", _D.q_v, "speed model error PSD [(m/s^2)^2 s]", 1e-12, 100.0),
    ParamSpec("q_pos", _D.q_pos, "position model error PSD [m^2/s]", 1e-12, 100.0),
    ParamSpec("q_bias", _D.q_bias, "gyro bias random walk PSD [(rad/s)^2/s]", 1e-20, 1.0),
    ParamSpec("q_phi_jerk", _D.q_phi_jerk, "roll_model kinematic: PSD of the lean's white "
              "jerk [(rad/s^3)^2 s]", 1e-6, 1e9),
    ParamSpec("q_psi_jerk", _D.q_psi_jerk, "roll_model kinematic: PSD of the heading's white "
              "jerk [(rad/s^3)^2 s]", 1e-6, 1e9),
    ParamSpec("roll_model", _D.roll_model, "lean dynamics of the process model: pointmass "
              "(Eq. 7), whipple (the linearised Carvallo-Whipple roll row and the trail in "
              "the heading rate) or kinematic (none: lean and heading from the gyro, the "
              "accelerometer correcting the lean; docs/estimation.md)"),
    ParamSpec("model_params", "paper", "the nominal bike file (a Whipple parameter set: paper, "
              "benchmark or a YAML file): the IMU's mount unless given below"),
    ParamSpec("imu_position_forward", math.nan, "the IMU's mount ahead of the rear contact "
              "point [m] (the accelerometer's lever arm; NaN: the bike file's imu_x)"),
    ParamSpec("imu_position_up", math.nan, "the IMU's mount above the ground [m] (NaN: the "
              "bike file's -imu_z)"),
    ParamSpec("roll_whipple_params", _D.roll_whipple_params, "Whipple parameter set of "
              "roll_model whipple: paper, benchmark or a YAML file"),
    # gating, late messages
    ParamSpec("gate_probability_imu", _D.gate_probability["imu"],
              "chi-square gate probability, IMU (1 = no gate)", 0.5, 1.0),
    ParamSpec("gate_probability_steer", _D.gate_probability["steer"],
              "chi-square gate probability, steer encoder", 0.5, 1.0),
    ParamSpec("gate_probability_wheel", _D.gate_probability["wheel"],
              "chi-square gate probability, wheel speed", 0.5, 1.0),
    ParamSpec("gate_probability_gnss", _D.gate_probability["gnss"],
              "chi-square gate probability, GNSS", 0.5, 1.0),
    ParamSpec("gate_max_consecutive", _D.gate_max_consecutive,
              "consecutive gate rejections after which a measurement is fused anyway", 1, 10000),
    ParamSpec("history_window_s", _D.history_window_s,
              "late-message window: older stamps are re-fused up to this age [s]", 0.01, 5.0),
    ParamSpec("max_future_s", 0.5, "a stamp this far ahead of the filter time is rejected "
              "(rejected_stamp) [s]", 0.01, 60.0),
    ParamSpec("restart_after", 50, "this many consecutive, mutually consistent out-of-window "
              "stamps (clock jump, long outage) restart the filter", 5, 100000),
    # initialisation
    ParamSpec("initial_heading", math.nan, "start heading [rad] from +x (map), "
              "counter-clockwise; NaN (default) = not given"),
    ParamSpec("initial_heading_sigma", 0.05, "std of a heading from the parameter or the "
              "reference path [rad]", 1e-4, 3.2),
    ParamSpec("heading_init_sigma", 0.035, "without a heading prior, the estimate becomes "
              "valid once the heading std from GNSS motion is below this [rad]", 1e-4, 3.2),
    ParamSpec("use_reference_path", True, "take the start heading from /bike/reference_path: "
              "the heading of the path pose nearest to the GNSS fix"),
    ParamSpec("path_start_radius_m", 3.0, "the nearest path pose must be this close to the fix "
              "for its heading to be used [m]", 0.0, 1000.0),
    ParamSpec("lockstep", False, "the graph runs in lockstep (bike run --lockstep): each tick's "
              "samples are fused in one order whatever order they arrive in (the joint "
              "states, the IMU, whose state is published, then the GNSS fix), and after a "
              "valid state the next tick waits for the steer command answering it"),
    ParamSpec("use_commands", True, "feed /bike/cmd/steer_rate and /bike/tracking_cmd speed "
              "to the process model"),
    ParamSpec("delta_dot_from_joint", False, "publish the steer joint velocity as delta_dot "
              "instead of the filter's"),
    # output
    ParamSpec("imu_timeout_s", 0.05, "without IMU for this long the watchdog publishes "
              "predictions with valid=false [s]", 0.005, 10.0),
    ParamSpec("max_speed", 25.0, "an estimate faster than this |v| is implausible: the "
              "filter is re-initialised (filter_failures) [m/s]", 1.0, 100.0),
    ParamSpec("max_predict_s", 0.5, "the watchdog predicts at most this far past the last "
              "sample; later states repeat that prediction [s]", 0.0, 10.0),
    ParamSpec("watchdog_rate_hz", 100.0, "rate of the IMU-timeout watchdog [Hz]", 1.0, 1000.0),
    ParamSpec("diagnostics_period_s", 1.0, "/diagnostics period [s]", 0.1, 60.0),
    ParamSpec("encoder_lost_s", 0.5, "an encoder (steer, wheel) seen once and then without "
              "an accepted sample this long while joint states arrive is lost: /diagnostics "
              "ERROR (the supervisor degrades the ride) [s]", 0.05, 60.0),
)


def _finite_float(v) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return math.nan
    return f


def core_config(p: dict) -> EstimatorConfig:
    """The core's :class:`EstimatorConfig` from the node parameters."""
    keys = ("gyro_sigma", "accel_sigma", "accel_x_unknown_vdot_sigma", "steer_sigma",
            "wheel_sigma", "gnss_sigma_m", "gnss_min_sigma_m", "steer_disturbance_psd",
            "q_steer_rate_free", "q_phi_ddot", "q_psi", "q_v", "q_pos", "q_bias",
            "q_phi_jerk", "q_psi_jerk",
            "gate_max_consecutive", "history_window_s", "roll_model", "roll_whipple_params")
    d = {k: p[k] for k in keys}
    fwd, up = p["imu_position_forward"], p["imu_position_up"]
    if not (math.isfinite(fwd) and math.isfinite(up)):
        from bike_model.whipple_params import WhippleParamsError, resolve

        try:
            nom = resolve(p["model_params"])
        except WhippleParamsError as exc:
            raise ParameterError(f"parameter 'model_params' refused: {exc}") from None
        fwd = fwd if math.isfinite(fwd) else nom["imu_x"]
        up = up if math.isfinite(up) else -nom["imu_z"]
    d["imu_position"] = (fwd, up)
    d["datum"] = (p["datum_lat"], p["datum_lon"], p["datum_alt"])
    d["gate_probability"] = {s: p[f"gate_probability_{s}"] for s in SENSOR_NAMES}
    try:
        return EstimatorConfig.from_dict(d)
    except ConfigError as exc:
        raise ParameterError(str(exc)) from exc


def path_poses(msg: Path) -> np.ndarray | None:
    """Rows ``(x, y, heading)`` of a path message (:func:`initialisation.path_rows`)."""
    return path_rows((p.position.x, p.position.y, p.orientation.x, p.orientation.y,
                      p.orientation.z, p.orientation.w) for p in (ps.pose for ps in msg.poses))


class _Counts:
    """Node-level counters of one sensor (the core keeps the filter's)."""

    __slots__ = ("received", "malformed", "rejected_stamp", "arrivals")

    def __init__(self):
        self.received = 0
        self.malformed = 0
        self.rejected_stamp = 0
        self.arrivals = deque(maxlen=4096)   # monotonic arrival times (rate)

    def rate(self, now: float, window: float) -> float:
        n = sum(1 for a in self.arrivals if a > now - window)
        return n / window


def setup_defaults(setup: str) -> dict:
    """The parameter defaults a setup gives this node (its estimator section, its nominal
    bike); ParameterError naming the file and the key when refused."""
    from bike_estimation.config import setup_node_params
    from bike_model.setup_file import SetupFileError, read_setup

    try:
        data, source = read_setup(setup)
        out = setup_node_params(data["estimator"], data["model_params"])
    except SetupFileError as exc:
        raise ParameterError(f"setup refused: {exc}") from exc
    except (TypeError, ValueError, AttributeError) as exc:
        raise ParameterError(f"setup refused: {setup}: estimator: {exc}") from exc
    names = {s.name for s in PARAMS}
    bad = sorted(set(out) - names)
    if bad:
        raise ParameterError(f"setup refused: {source}: estimator: no such estimator_node "
                             f"parameter(s) {bad}")
    return out


#: lockstep: the MPC's sample time (it answers the states on this grid)


class EstimatorNode(Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        defaults = yaml_defaults(package_config("bike_estimation", "estimator_node.yaml"),
                                 NODE_NAME)
        setup = declare_parameters(self, PARAMS[:1], read_only=True)["setup"]
        defaults.update(setup_defaults(setup))
        p = declare_parameters(self, PARAMS, defaults,
                               read_only=True)   # the filter is configured once, at start
        h0 = _finite_float(p["initial_heading"])
        if math.isfinite(h0) and abs(h0) > 4.0 * math.pi:
            raise ParameterError(f"parameter 'initial_heading' refused: {h0} outside +-4 pi "
                                 "(or NaN for 'not given')")
        self.p = p
        self.initial_heading = h0 if math.isfinite(h0) else None
        self._init_sigmas = InitSigmas(heading=p["initial_heading_sigma"],
                                       wheel=p["wheel_sigma"])
        params = None
        if p["params_file"]:
            from bike_model.params import ParamsError, load_params

            try:
                params = load_params(p["params_file"])
            except ParamsError as exc:
                raise ParameterError(f"parameter 'params_file': {exc}") from exc
        self.config = core_config(p)
        self.est = BikeEstimator(params, self.config)
        self.fall_angle = self.est.params.fall_angle_rad
        self.wheel_radius = float(p["wheel_radius"])

        self.counts = {s: _Counts() for s in SENSOR_NAMES}
        self.counts["joints"] = _Counts()
        self.counts["steer_cmd"] = _Counts()
        self.counts["tracking_cmd"] = _Counts()
        # filter time of the stamps: clock steps re-base it, long outages restart the filter
        self.timebase = TimeBase(self.config.history_window_s, p["max_future_s"],
                                 restart_after=p["restart_after"])
        self.restarts = 0
        self.initialised = False
        self.heading_source = ""
        self.path = None            # (x, y, psi) of the reference path start
        self._seen_since_reset = set()
        #: the encoder clock (:meth:`_encoder_clock`) at the newest accepted sample per
        #: encoder; the lost ones
        self._encoder_ok: dict[str, float] = {}
        self._encoders_lost: tuple = ()
        self._u = None              # held steer-rate command
        self._vcmd = None           # held speed command
        self._joint_rate = math.nan  # last steer joint velocity
        self._last_pub_t = -math.inf    # stamp of the last published (fused) state
        self._last_stale_t = -math.inf  # stamp of the last watchdog prediction
        self._last_imu_t = None
        self._last_imu_wall = None
        self._joints_t = -math.inf   # lockstep: the stamp of the joint states fused last [s]
        self._fix = None                # (t, east, north) of the newest GNSS fix
        self.published = 0
        self.published_stale = 0
        self._pub_walls = deque(maxlen=4096)
        self._proc_ms = deque(maxlen=1000)   # IMU callback: receive -> publish
        # latency budget (bike_common.latency): IMU sample age at callback entry, and the
        # age of the published state's stamp at publish
        self.age_entry = AgeStats()
        self.age_publish = AgeStats()
        self._pub_stamp_ns = 0
        self._last_wheel_speed = 0.0
        self._node_clock = self.get_clock()

        self.pub_state = self.create_publisher(BikeState, topics.STATE, CONTROL_PUB_QOS)
        self.nan_fault = NanFault(self)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, DEFAULT_PUB_QOS)
        self.filter_failures = 0
        self._valid_published = False
        self._last_state: BikeState | None = None
        steer_cb, tracking_cb = self.on_steer_cmd, self.on_tracking_cmd
        if p["lockstep"]:
            self._imu_ns = -1                    # stamp of the newest tick fused
            self._gnss_ns = -1                   # ... GNSS fix fused
            self.ls_repeats = 0                  # samples the plant sent again (dropped)
            self.ls_republished = 0              # ... that had the last state published again
            self._ls_pending: list = []          # samples not fused yet: (kind, ns, msg)
            self._ls_answer_ns: int | None = None   # a valid state waiting for its command

            def imu_cb(m):
                self._ls_sample("imu", m)

            def joints_cb(m):
                self._ls_sample("joints", m)

            def gnss_cb(m):
                self._ls_sample("gnss", m)

            steer_cb, tracking_cb = self._ls_steer_cmd, self._ls_tracking_cmd
            self._ls_mpc_ns: int | None = None   # a grid state waiting for the MPC's answer
            self.create_subscription(MpcStatus, topics.MPC_STATUS, self._ls_mpc_status,
                                     CONTROL_QOS)
            from std_msgs.msg import String

            self._ls_mpc_dropped = False   # the ride goes on without the MPC (a kill)
            self.create_subscription(String, topics.LOCKSTEP_DROPPED, self._ls_dropped,
                                     LATCHED_QOS)
        else:
            imu_cb, joints_cb, gnss_cb = self.on_imu, self.on_joints, self.on_gnss
        self.create_subscription(Imu, topics.IMU, self._guarded(imu_cb), SENSOR_QOS)
        self.create_subscription(JointState, topics.JOINT_STATES, self._guarded(joints_cb),
                                 SENSOR_QOS)
        self.create_subscription(NavSatFix, topics.GNSS, self._guarded(gnss_cb),
                                 SENSOR_QOS)
        if p["use_commands"]:
            self.create_subscription(SteerRateCommand, topics.STEER_RATE_CMD,
                                     steer_cb, CONTROL_QOS)
            self.create_subscription(TrackingCommand, topics.TRACKING_CMD,
                                     tracking_cb, CONTROL_QOS)
        if p["use_reference_path"]:
            self.create_subscription(Path, topics.REFERENCE_PATH, self.on_path, LATCHED_QOS)
        self.create_timer(1.0 / p["watchdog_rate_hz"], self.on_watchdog)
        self.create_timer(p["diagnostics_period_s"], self.on_diag)
        src = (f"parameter ({self.initial_heading:.3f} rad)" if self.initial_heading is not None
               else ("reference path or GNSS motion" if p["use_reference_path"]
                     else "GNSS motion"))
        self.get_logger().info(
            f"estimator up: datum {self.config.datum}, wheel radius {self.wheel_radius} m, "
            f"heading from {src}, commands {'on' if p['use_commands'] else 'off'}")

    # ------------------------------------------------------------------ time
    def _time(self, name: str, stamp) -> float | None:
        """Filter time [s] of a stamp, or None when the node rejects the stamp."""
        try:
            ns = stamp_to_ns(stamp)
        except Exception:  # noqa: BLE001 - a malformed stamp must not stop the node
            ns = 0
        c = self.counts[name]
        if ns <= 0:
            c.rejected_stamp += 1
            return None
        pl = self.timebase.place(ns, time.monotonic_ns(), name, self.est.t)
        if pl.verdict == "rebased":
            self.get_logger().warn(
                f"sensor stamps stepped by {pl.offset_s:+.3f} s (a clock step: every sensor "
                "moved together, the messages kept coming): the filter goes on, re-based")
        elif pl.verdict == "restart":
            self._restart(ns)
        elif pl.verdict == "ahead":
            c.rejected_stamp += 1
        return pl.t   # behind: the core drops it and counts dropped_late

    def _guarded(self, callback):
        """A sensor callback that never takes the node down: a numerical failure of the
        filter (non-finite covariance, singular innovation) is counted, logged and answered
        by re-initialising the filter (valid=false until it is initialised again)."""
        def run(msg):
            try:
                callback(msg)
            except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
                self._filter_failed(f"{type(exc).__name__}: {exc}")
        return run

    def _filter_failed(self, why: str) -> None:
        self.filter_failures += 1
        self.get_logger().error(f"filter failure ({why}): re-initialising the filter",
                                throttle_duration_sec=1.0)
        self._reset_filter(self.timebase.t0_ns)

    def _restart(self, ns: int) -> None:
        self.restarts += 1
        self.get_logger().warn(
            f"sensor stamps moved out of the filter window for {self.p['restart_after']} "
            "consecutive messages: restarting the filter on the new time base")
        self._reset_filter(ns)

    def _reset_filter(self, ns) -> None:
        self.est.reset()
        self.timebase.reset(ns)
        self.initialised = False
        self.heading_source = ""
        self._seen_since_reset = set()
        self._last_pub_t = -math.inf
        self._last_stale_t = -math.inf
        self._last_imu_t = None
        self._fix = None

    def _stamp_of(self, t: float):
        from builtin_interfaces.msg import Time as TimeMsg

        ns = self.timebase.t0_ns + int(round(t * 1e9))
        return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    # ------------------------------------------------------------------ sensors
    # ------------------------------------------------------------------ lockstep order
    def _ls_sample(self, kind: str, msg) -> None:
        ns = stamp_to_ns(msg.header.stamp)
        if ns <= (self._gnss_ns if kind == "gnss" else self._imu_ns) or any(
                k == kind and n == ns for k, n, _ in self._ls_pending):
            self.ls_repeats += 1   # the plant sent a tick again: fused once
            waiting = self._ls_answer_ns is not None or self._ls_mpc_ns is not None
            if kind == "imu" and self._last_state is not None and (
                    ns == self._imu_ns or (ns > self._imu_ns and waiting)):
                # ... but what was lost (a reader that matched late) may be its state, or
                # the answer to the last state that the next tick waits behind: that state
                # again (balance and the MPC answer a state again with the same answer)
                self.ls_republished += 1
                self.pub_state.publish(self._last_state)
            return
        self._ls_pending.append((kind, ns, msg))
        self._ls_drain()

    def _ls_drain(self) -> None:
        """Fuse the complete ticks in stamp order: joint states, IMU (the published state),
        GNSS; a tick after a valid state waits for the command answering that state (the
        plant applies it over the next 10 ms, and so does the filter's prediction)."""
        pend = self._ls_pending
        while True:
            for item in [x for x in pend if x[0] == "gnss" and x[1] <= self._imu_ns]:
                pend.remove(item)
                self._gnss_ns = max(self._gnss_ns, item[1])
                self.on_gnss(item[2])
            if self._ls_answer_ns is not None or self._ls_mpc_ns is not None:
                return
            if self.p["use_reference_path"] and self.path is None:
                return   # its heading prior first: the start does not depend on its arrival
            ticks = sorted({ns for kind, ns, _ in pend if kind != "gnss"})
            if not ticks:
                return
            ns = ticks[0]
            joints = [x for x in pend if x[0] == "joints" and x[1] == ns]
            imu = [x for x in pend if x[0] == "imu" and x[1] == ns]
            # a tick without its IMU sample (an IMU fault) is complete once a later tick's
            # IMU sample has come (one topic arrives in order; a later tick's joint states
            # alone may overtake this tick's IMU sample when balance's fallback answered it)
            if not joints or not (imu or any(k == "imu" and n > ns for k, n, _ in pend)):
                return
            for item in (*joints, *imu):
                pend.remove(item)
            self._joints_t = ns * 1e-9   # the encoders age on the stamps, as the plant's
            for item in joints:
                self.on_joints(item[2])
            self._imu_ns = ns   # ticks are fused in stamp order, each once
            if not imu:
                continue   # no IMU: no state, nothing answers it
            self._valid_published = False
            self.on_imu(imu[-1][2])
            # the lockstep graph's contract (bike_common.lockstep): the balance node answers
            # every valid state, the MPC every state on its grid, from the first on (waiting
            # only once an answer had come raced the first answer against the next tick)
            if self._valid_published and self.p["use_commands"]:
                self._ls_answer_ns = ns
            if (self.p["use_commands"] and lockstep_grid.on_mpc_grid(ns)
                    and not self._ls_mpc_dropped):
                self._ls_mpc_ns = ns   # (without commands its tracking command is not heard)

    def _ls_mpc_answer(self, ns: int) -> None:
        if self._ls_mpc_ns is not None and ns >= self._ls_mpc_ns:
            self._ls_mpc_ns = None
            self._ls_drain()

    def _ls_dropped(self, msg) -> None:
        """The plant goes on without these nodes (bike_common.lockstep): no grid state waits
        for the MPC any more (whenever this arrives: the wait only delays)."""
        if "mpc_node" in lockstep_grid.dropped_nodes(msg.data) and not self._ls_mpc_dropped:
            self._ls_mpc_dropped = True
            self.get_logger().warn("lockstep: the ride goes on without mpc_node")
            self._ls_mpc_ns = None
            self._ls_drain()

    def _ls_t(self, ns: int) -> float | None:
        """The filter time of the state stamped ``ns`` a command answers: the plant applies
        it from there, over the tick that starts there, so where the command lands does not
        depend on when it arrived (one that came after the next tick was fused is put in its
        place by the filter's re-run). None for no state (stamp 0) or no time base yet."""
        t0 = self.timebase.t0_ns
        return (ns - t0) * 1e-9 if t0 is not None and ns > 0 else None

    def _ls_tracking_cmd(self, msg: TrackingCommand) -> None:
        ns = stamp_to_ns(msg.state_stamp)
        self.on_tracking_cmd(msg, self._ls_t(ns))
        self._ls_mpc_answer(ns)

    def _ls_mpc_status(self, msg: MpcStatus) -> None:
        if not lockstep_grid.mpc_commands(msg.status):
            self._ls_mpc_answer(stamp_to_ns(msg.header.stamp))   # it commands nothing

    def _ls_steer_cmd(self, msg: SteerRateCommand) -> None:
        ns = stamp_to_ns(msg.state_stamp)
        if ns > 0:
            self.on_steer_cmd(msg, self._ls_t(ns))
        else:
            # balance's IMU fallback answers no state: where it would land in the filter
            # depends on when it arrives, so in lockstep the prediction goes without it
            self.counts["steer_cmd"].received += 1
        if self._ls_answer_ns is not None and (ns == 0 or ns >= self._ls_answer_ns):
            self._ls_answer_ns = None
            self._ls_drain()

    def on_imu(self, msg: Imu) -> None:
        wall = time.monotonic()
        c = self.counts["imu"]
        c.received += 1
        c.arrivals.append(wall)
        t = self._time("imu", msg.header.stamp)
        if t is None:
            return
        now_ns = self._node_clock.now().nanoseconds
        stamp_ns = stamp_to_ns(msg.header.stamp)
        self.age_entry.add((now_ns - stamp_ns) * 1e-6, stamp_ns)
        try:
            av, la = msg.angular_velocity, msg.linear_acceleration
            self.est.on_imu(t, (av.x, av.y, av.z), (la.x, la.y, la.z))
        except (TypeError, ValueError):
            c.malformed += 1
            return
        self._after_measurement()
        self._last_imu_wall = wall
        ft = self.est.t
        if ft is not None and ft > self._last_pub_t:
            stamp = msg.header.stamp if ft == t else self._stamp_of(ft)
            self._publish(self.est.estimate(), stamp, valid=self.initialised)
        elif t > self._last_pub_t:      # a rejected sample with a good stamp: predict to it
            self._publish(self.est.estimate(t), msg.header.stamp, valid=self.initialised)
        else:
            return
        self._last_imu_t = self._last_pub_t
        self._proc_ms.append((time.monotonic() - wall) * 1e3)
        self.age_publish.add((self._node_clock.now().nanoseconds - self._pub_stamp_ns) * 1e-6,
                             self._pub_stamp_ns)

    def on_joints(self, msg: JointState) -> None:
        c = self.counts["joints"]
        c.received += 1
        c.arrivals.append(time.monotonic())
        try:
            names = list(msg.name)
            pos, vel = list(msg.position), list(msg.velocity)
        except Exception:  # noqa: BLE001
            c.malformed += 1
            return
        steer = wheel = steer_rate = None
        if topics.JOINT_STEER in names:
            i = names.index(topics.JOINT_STEER)
            if i < len(pos):
                steer = pos[i]
            if i < len(vel):
                steer_rate = vel[i]
        if topics.JOINT_REAR_WHEEL in names:
            i = names.index(topics.JOINT_REAR_WHEEL)
            if i < len(vel):
                wheel = vel[i]
        if steer is None:
            self.counts["steer"].malformed += 1
        if wheel is None:
            self.counts["wheel"].malformed += 1
        if steer is None and wheel is None:
            c.malformed += 1
            return
        t = self._time("joints", msg.header.stamp)
        if t is None:
            return
        now = self._encoder_clock()
        if steer is not None:
            self.counts["steer"].received += 1
            if self.est.on_steer(t, steer):
                self._seen_since_reset.add("steer")
                self._encoder_ok["steer"] = now
            if steer_rate is not None and math.isfinite(steer_rate):
                self._joint_rate = float(steer_rate)
        if wheel is not None:
            self.counts["wheel"].received += 1
            speed = float(wheel) * self.wheel_radius
            if math.isfinite(speed):
                self._last_wheel_speed = speed
            if self.est.on_wheel(t, speed):
                self._seen_since_reset.add("wheel")
                self._encoder_ok["wheel"] = now
        lost = self._lost_encoders(now)
        if lost != self._encoders_lost:   # say a loss (or its end) at once, not at 1 Hz
            self._encoders_lost = lost
            if lost:
                self.get_logger().error(f"encoder lost: {', '.join(lost)}")
            self.on_diag()
        self._after_measurement()

    def _encoder_clock(self) -> float:
        """What the encoders' ages run on: the monotonic clock; in lockstep the newest joint
        states' stamp [s] (wall time there runs at the chain's pace, not the bike's)."""
        return self._joints_t if self.p["lockstep"] else time.monotonic()

    def _lost_encoders(self, now: float) -> tuple:
        """The encoders seen once and without an accepted sample for ``encoder_lost_s``."""
        lim = self.p["encoder_lost_s"]
        return tuple(n for n in ("steer", "wheel")
                     if n in self._encoder_ok and now - self._encoder_ok[n] > lim)

    def on_gnss(self, msg: NavSatFix) -> None:
        c = self.counts["gnss"]
        c.received += 1
        c.arrivals.append(time.monotonic())
        if msg.status.status < NavSatStatus.STATUS_FIX:
            c.malformed += 1          # no fix: nothing to fuse
            return
        t = self._time("gnss", msg.header.stamp)
        if t is None:
            return
        cov = None
        if msg.position_covariance_type != NavSatFix.COVARIANCE_TYPE_UNKNOWN:
            cov = np.asarray(msg.position_covariance, float)
        lat, lon, alt = float(msg.latitude), float(msg.longitude), float(msg.altitude)
        if not (math.isfinite(lat) and math.isfinite(lon) and math.isfinite(alt)):
            self.est.on_gnss(t, lat, lon, alt, cov)   # counted by the core (rejected_nan)
            return
        if abs(lat) > 90.0 or abs(lon) > 180.0:
            c.malformed += 1
            return
        e, n, _u = pymap3d.geodetic2enu(lat, lon, alt, *self.config.datum)
        if self.est.on_gnss_enu(t, float(e), float(n), cov):
            self._seen_since_reset.add("gnss")
            if self._fix is None or t >= self._fix[0]:
                self._fix = (t, float(e), float(n))
        self._after_measurement()

    # ------------------------------------------------------------------ commands, path
    def on_steer_cmd(self, msg: SteerRateCommand, t: float | None = None) -> None:
        self.counts["steer_cmd"].received += 1
        u = float(msg.steer_rate) if msg.enable else 0.0
        self._u = u if math.isfinite(u) else None
        self._send_commands(t)

    def on_tracking_cmd(self, msg: TrackingCommand, t: float | None = None) -> None:
        self.counts["tracking_cmd"].received += 1
        v = float(msg.speed)
        self._vcmd = v if math.isfinite(v) and v >= 0.0 else None
        self._send_commands(t)

    def _send_commands(self, t: float | None = None) -> None:
        """Commands are held from the newest sensor stamp on (the plant applies them on
        arrival, i.e. just after that sample): no clock of another node is needed. In
        lockstep from the answered state's time ``t`` (:meth:`_ls_t`)."""
        if self.est.t is not None and (self._u is not None or self._vcmd is not None):
            self.est.on_command(self.est.t if t is None else min(t, self.est.t), self._u,
                                self._vcmd)

    def on_path(self, msg: Path) -> None:
        poses = path_poses(msg)
        if poses is None:
            self.get_logger().warn("reference path without a usable pose: ignored")
            return
        self.path = poses
        if self.p["lockstep"]:
            self._ls_drain()
        self.get_logger().info(f"reference path: {len(poses)} poses, start "
                               f"({poses[0, 0]:.2f}, {poses[0, 1]:.2f}), heading "
                               f"{poses[0, 2]:.4f} rad")
        self._after_measurement()

    # ------------------------------------------------------------------ initialisation
    def _after_measurement(self) -> None:
        why = implausible(self.est.x, self.est.P, self.p["max_speed"])
        if why is not None:
            self._filter_failed(why)
            return
        if self.initialised or self.est.t is None:
            return
        if not {"gnss", "wheel", "steer"} <= self._seen_since_reset:
            return
        P = self.est.P
        psi, src = self._heading_prior()
        if psi is None:
            # no prior: wait for the core's GNSS-motion bootstrap to bring the heading sigma
            # below heading_init_sigma (an EKF started at psi = 0 +- pi also shrinks the
            # variance by itself, hence a strict threshold rather than "bootstrapped")
            if P[PSI, PSI] > self.p["heading_init_sigma"] ** 2:
                return
            self.heading_source = "gnss_motion"
        else:
            x0, P0 = initial_state(self.est.x, P, self.est.t, psi, self._last_wheel_speed,
                                   self._fix, self._init_sigmas)
            self.est.reset(x0, P0, t0=self.est.t)
            self.heading_source = src
            self._send_commands()
        self.initialised = True
        e = self.est.estimate()
        self.get_logger().info(
            f"initialised at t = {e.t:.3f} s: x {e.x:.2f} y {e.y:.2f} psi {e.psi:.4f} "
            f"v {e.v:.2f} (heading from {self.heading_source})")

    def _heading_prior(self):
        return heading_prior(self.initial_heading, self.path, self._fix,
                             self.p["path_start_radius_m"])

    # ------------------------------------------------------------------ output
    def _publish(self, e, stamp, valid: bool, stale: bool = False) -> None:
        m = BikeState()
        m.header.stamp = stamp
        m.header.frame_id = topics.MAP_FRAME
        s = e.state
        m.x, m.y, m.psi, m.v = float(s[0]), float(s[1]), float(s[2]), float(s[3])
        m.v_dot = float(e.v_dot)
        m.phi, m.phi_dot, m.delta, m.delta_dot = (float(s[4]), float(s[5]), float(s[6]),
                                                  float(s[7]))
        if self.p["delta_dot_from_joint"] and math.isfinite(self._joint_rate):
            m.delta_dot = self._joint_rate
        m.covariance = e.cov[:8, :8].reshape(-1)
        m.valid = bool(valid and e.valid)
        m.fallen = bool(valid and abs(s[PHI]) > self.fall_angle)
        if self.nan_fault.active():   # injected (bike faults run --fault nan:estimator_node)
            nan = math.nan
            m.x = m.y = m.psi = m.v = m.v_dot = m.phi = m.phi_dot = m.delta = nan
            m.delta_dot = nan
            m.covariance = [nan] * 64
        self.pub_state.publish(m)
        self._last_state = m
        self._valid_published = m.valid and not m.fallen
        self._pub_stamp_ns = stamp_to_ns(stamp)
        if stale:
            self.published_stale += 1
            return
        self._last_pub_t = e.t
        self.published += 1
        self._pub_walls.append(time.monotonic())

    def on_watchdog(self) -> None:
        """No IMU for ``imu_timeout_s``: publish the prediction (valid=false) at this rate.

        The stamp runs on from the last IMU stamp with the wall clock (the time the prediction
        refers to); the state is predicted at most ``max_predict_s`` past the filter time.
        """
        if self._last_imu_wall is None or self.est.t is None or self._last_imu_t is None:
            return
        if self.p["lockstep"]:
            return   # the plant waits for this node: no sample is ever late
        elapsed = time.monotonic() - self._last_imu_wall
        if elapsed < self.p["imu_timeout_s"]:
            return
        t = self._last_imu_t + elapsed
        if t <= self._last_stale_t:
            return
        e = self.est.estimate(min(max(t, self.est.t), self.est.t + self.p["max_predict_s"]))
        self._publish(e, self._stamp_of(t), valid=False, stale=True)
        self._last_stale_t = t

    def _status(self) -> tuple[int, str, dict]:
        now = time.monotonic()
        win = self.p["diagnostics_period_s"]
        st = self.est.stats
        values = {}
        for name in SENSOR_NAMES:
            s, c = st[name], self.counts[name]
            src = self.counts["joints"] if name in ("steer", "wheel") else c
            values[f"{name}.rate_hz"] = f"{src.rate(now, win):.1f}"
            values[f"{name}.received"] = c.received
            values[f"{name}.accepted"] = s.accepted
            values[f"{name}.rejected_nan"] = s.rejected_nan
            values[f"{name}.rejected_gate"] = s.rejected_gate
            values[f"{name}.dropped_late"] = s.dropped_late
            values[f"{name}.delayed"] = s.delayed
            values[f"{name}.forced"] = s.forced
            values[f"{name}.rejected_stamp"] = c.rejected_stamp
            values[f"{name}.malformed"] = c.malformed
            values[f"{name}.nis_mean"] = f"{s.nis_mean:.3f}"
            values[f"{name}.nis_last"] = f"{s.nis_last:.3f}"
        acc = st.get("accel")   # roll_model kinematic: the accelerometer's own update
        if acc is not None:
            values["accel.accepted"] = acc.accepted
            values["accel.rejected_gate"] = acc.rejected_gate
            values["accel.forced"] = acc.forced
            values["accel.nis_mean"] = f"{acc.nis_mean:.3f}"
        values["joints.malformed"] = self.counts["joints"].malformed
        values["joints.rejected_stamp"] = self.counts["joints"].rejected_stamp
        values["steer_cmd.received"] = self.counts["steer_cmd"].received
        values["tracking_cmd.received"] = self.counts["tracking_cmd"].received
        values["state.rate_hz"] = f"{sum(1 for a in self._pub_walls if a > now - win) / win:.1f}"
        values["state.published"] = self.published
        values["state.published_stale"] = self.published_stale
        proc = sorted(self._proc_ms)
        if proc:
            values["imu_to_publish_p50_ms"] = f"{proc[len(proc) // 2]:.3f}"
            p99 = proc[min(len(proc) - 1, int(0.99 * len(proc)))]
            values["imu_to_publish_p99_ms"] = f"{p99:.3f}"
        values["initialised"] = self.initialised
        values["heading_source"] = self.heading_source or "none"
        values["restarts"] = self.restarts
        values["rebases"] = self.timebase.rebases
        values["filter_failures"] = self.filter_failures
        values["reruns"] = self.est.n_reruns
        if self._last_imu_wall is None:
            return WARN, "waiting for IMU", values
        if now - self._last_imu_wall > self.p["imu_timeout_s"]:
            return ERROR, "IMU timeout: publishing predictions with valid=false", values
        lost = self._lost_encoders(self._encoder_clock())
        values["encoders_lost"] = ",".join(lost)
        if lost:
            return ERROR, (f"{' and '.join(lost)} encoder lost: no accepted sample for "
                           f"{self.p['encoder_lost_s']:g} s"), values
        if not self.initialised:
            return WARN, "initialising (needs GNSS fix, wheel, steer and heading)", values
        return OK, "ok", values

    def on_diag(self) -> None:
        level, message, values = self._status()
        self.pub_diag.publish(diagnostic_array(self, level, message, values))

    def on_shutdown(self) -> None:
        level, message, values = self._status()
        summary = {"message": message, "published": self.published,
                   "published_stale": self.published_stale, "restarts": self.restarts,
                   "rebases": self.timebase.rebases,
                   "filter_failures": self.filter_failures,
                   "imu_age_at_entry": self.age_entry.summary(),
                   "state_age_at_publish": self.age_publish.summary(),
                   "stats": self.est.stats_dict(),
                   "node": {k: {"received": c.received, "malformed": c.malformed,
                                "rejected_stamp": c.rejected_stamp}
                            for k, c in self.counts.items()}}
        summary["nan_fault"] = self.nan_fault.summary()
        if self.p["lockstep"]:
            summary["lockstep"] = {"repeats": self.ls_repeats,
                                   "republished": self.ls_republished}
        print("estimator_node summary " + json.dumps(summary, default=str), flush=True)
        write_trace("estimator_node", {"imu_age_at_entry": self.age_entry,
                                       "state_age_at_publish": self.age_publish})


def main(args=None):
    sys.exit(run_node(EstimatorNode, args))


if __name__ == "__main__":
    main()
