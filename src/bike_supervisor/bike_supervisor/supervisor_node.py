"""``supervisor``: the safety supervisor on the graph (thin wrapper of :class:`Supervisor`).

Subscribes every sensor topic, /bike/state, /bike/mpc/status, /bike/balance/status,
/bike/plant/status and /diagnostics; publishes /bike/supervisor/status (SupervisorStatus) at
``rate_hz`` (20 Hz) and /diagnostics (1 Hz and on every mode change). Every age is taken on
``time.monotonic()`` at the message's arrival (never a header stamp), so sim time and clock
steps do not move the watchdogs; in lockstep (``lockstep`` true) on the node clock instead,
which the lockstep plant moves, so the watchdogs and ramps count plant time. Services:
``~/estop`` (std_srvs/Trigger, any node may ask for the e-stop) and, only with
``operator_release: true``, ``~/release_estop`` (the explicit operator action; without it
the e-stop stays latched until the supervisor is restarted), and ``~/arm`` (the operator's
arm, ``bike arm``: with ``require_arm`` the ride starts only then; after STOPPED it starts a
new ride). Each status carries this process's ``session`` and the ``arm_seq``: the consumers
follow one supervisor and hold a stop until an arm made after it (bike_common.command_gate).
The exit summary prints the mode history (``supervisor summary {...}``). docs/safety.md.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState, NavSatFix, NavSatStatus
from std_srvs.srv import Trigger

from bike_common import lockstep as lockstep_grid
from bike_common import topics
from bike_common.node import (
    CONTROL_QOS,
    DEFAULT_PUB_QOS,
    DEFAULT_QOS,
    ERROR,
    LATCHED_QOS,
    OK,
    SENSOR_QOS,
    WARN,
    ParameterError,
    ParamSpec,
    declare_parameters,
    diagnostic_array,
    package_config,
    run_node,
    yaml_defaults,
)
from bike_msgs.msg import BalanceStatus, BikeState, MpcStatus, PlantStatus, SupervisorStatus
from bike_supervisor.supervisor import (
    ESTOP,
    STARTUP,
    STOPPED,
    STOPPING,
    TRACKING,
    Supervisor,
    SupervisorConfig,
    SupervisorError,
)

NODE_NAME = "supervisor"
_D = SupervisorConfig()

PARAMS = (
    ParamSpec("rate_hz", 20.0, "status rate [Hz]", 5.0, 100.0),
    ParamSpec("lockstep", False, "the graph runs in lockstep (bike run --lockstep, "
              "use_sim_time): ages and ramps on the node clock, which only moves with the "
              "plant (a host stall is no timeout), and a status answers each state stamped on "
              "the rate's grid instead of a timer"),
    ParamSpec("imu_timeout_s", _D.timeouts["imu"], "IMU lost after [s]", 0.01, 5.0),
    ParamSpec("joints_timeout_s", _D.timeouts["joints"], "encoders lost after [s]", 0.01, 5.0),
    ParamSpec("gnss_timeout_s", _D.timeouts["gnss"], "GNSS lost after [s]", 0.05, 10.0),
    ParamSpec("state_timeout_s", _D.timeouts["state"], "estimator lost after [s]", 0.01, 5.0),
    ParamSpec("mpc_timeout_s", _D.timeouts["mpc"], "MPC lost after [s]", 0.05, 10.0),
    ParamSpec("balance_timeout_s", _D.timeouts["balance"], "balance lost after [s]",
              0.01, 5.0),
    ParamSpec("plant_timeout_s", _D.timeouts["plant"], "plant/bridge status lost after [s]",
              0.05, 10.0),
    ParamSpec("converge_pos_std", _D.converge_pos_std, "STARTUP -> TRACKING: position std "
              "below [m]", 0.01, 10.0),
    ParamSpec("converge_lean_std", _D.converge_lean_std, "STARTUP -> TRACKING: lean std "
              "below [rad]", 1e-4, 0.5),
    ParamSpec("converge_hold_s", _D.converge_hold_s, "converged this long first [s]",
              0.0, 10.0),
    ParamSpec("degraded_pos_std", _D.degraded_pos_std, "position std above: DEGRADED [m]",
              0.01, 100.0),
    ParamSpec("stop_lean_std", _D.stop_lean_std, "lean std above: STOPPING [rad]", 1e-4, 1.0),
    ParamSpec("recover_hold_s", _D.recover_hold_s, "DEGRADED -> TRACKING after this long "
              "without a reason [s]", 0.05, 60.0),
    ParamSpec("degraded_max_s", _D.degraded_max_s, "DEGRADED longer: STOPPING [s]",
              0.5, 600.0),
    ParamSpec("startup_timeout_s", _D.startup_timeout_s, "STARTUP longer: STOPPING [s]",
              1.0, 600.0),
    ParamSpec("startup_stop_hold_s", _D.startup_stop_hold_s, "in STARTUP a stop reason must "
              "hold this long before STOPPING [s]", 0.05, 60.0),
    ParamSpec("diag_stop_hold_s", _D.diag_stop_hold_s, "an ERROR of the bridge's diagnostics "
              "must hold this long before STOPPING [s]", 0.01, 5.0),
    ParamSpec("max_lean", _D.max_lean, "lean-setpoint limit in TRACKING [rad]", 0.0, 1.0),
    ParamSpec("degraded_lean", _D.degraded_lean, "lean-setpoint limit in DEGRADED [rad]",
              0.0, 1.0),
    ParamSpec("lean_limit_rate", _D.lean_limit_rate, "the lean limit moves at most this fast "
              "[rad/s]", 0.001, 10.0),
    ParamSpec("soft_start_s", _D.soft_start_s, "after the first TRACKING the lean limit rises "
              "only at soft_start_lean_rate this long [s]", 0.0, 60.0),
    ParamSpec("soft_start_lean_rate", _D.soft_start_lean_rate, "lean-limit rise rate of the "
              "soft start [rad/s]", 0.001, 10.0),
    ParamSpec("degraded_speed", _D.degraded_speed, "speed limit in DEGRADED [m/s]", 0.0, 20.0),
    ParamSpec("decel_degraded", _D.decel_degraded, "deceleration to degraded_speed [m/s^2]",
              0.01, 10.0),
    ParamSpec("decel_stopping", _D.decel_stopping, "deceleration in STOPPING [m/s^2]",
              0.01, 10.0),
    ParamSpec("stopped_speed", _D.stopped_speed, "STOPPING -> STOPPED below [m/s]", 0.0, 5.0),
    ParamSpec("fallback_max_s", _D.fallback_max_s, "balance on its IMU fallback this long: "
              "STOPPING [s]", 0.05, 10.0),
    ParamSpec("max_cross_track_m", _D.max_cross_track_m, "the MPC's |cross-track error| "
              "above: DEGRADED [m]", 0.1, 100.0),
    ParamSpec("max_speed", 0.0, "the ride's top speed [m/s]: faster than overspeed_factor x "
              "it for overspeed_hold_s is STOPPING (0: no check)", 0.0, 30.0),
    ParamSpec("overspeed_factor", _D.overspeed_factor, "see max_speed", 1.0, 3.0),
    ParamSpec("overspeed_hold_s", _D.overspeed_hold_s, "see max_speed [s]", 0.05, 10.0),
    ParamSpec("mpc_period_s", _D.mpc_period_s, "the MPC's status period [s]", 0.01, 1.0),
    ParamSpec("mpc_late_cycles", _D.mpc_late_cycles, "the MPC's status this many periods "
              "overdue: the advisory reason mpc_late", 0.5, 20.0),
    ParamSpec("diag_timeout_s", _D.diag_timeout_s, "a watched node's /diagnostics silent this "
              "long: DEGRADED (real time; in lockstep the 1 Hz diagnostics run on the wall "
              "clock and their age is not watched) [s]", 1.5, 60.0),
    ParamSpec("refusal_hold_s", _D.refusal_hold_s, "balance, the MPC or the plant refused an "
              "input (NaN, Inf) in the last this long: the advisory reason "
              "<consumer>_refusing [s]",
              0.1, 10.0),
    ParamSpec("operator_release", False, "offer ~/release_estop (the operator's e-stop "
              "release); false: the e-stop stays latched"),
    ParamSpec("require_arm", False, "STARTUP -> TRACKING only after the operator's arm "
              "(~/arm, std_srvs/Trigger; bike arm; bike run arms once the graph is up)"),
)


def _config(p: dict) -> SupervisorConfig:
    timeouts = {k: p[f"{k}_timeout_s"] for k in ("imu", "joints", "gnss", "state", "mpc",
                                                 "balance", "plant")}
    names = ("converge_pos_std", "converge_lean_std", "converge_hold_s", "degraded_pos_std",
             "stop_lean_std", "recover_hold_s", "degraded_max_s", "startup_timeout_s",
             "startup_stop_hold_s", "diag_stop_hold_s",
             "max_lean", "degraded_lean", "lean_limit_rate", "soft_start_s",
             "soft_start_lean_rate", "degraded_speed",
             "decel_degraded", "decel_stopping", "stopped_speed", "fallback_max_s",
             "max_cross_track_m", "overspeed_factor", "overspeed_hold_s", "mpc_period_s",
             "mpc_late_cycles", "diag_timeout_s", "refusal_hold_s")
    return SupervisorConfig(timeouts=timeouts, max_speed=p["max_speed"] or math.inf,
                            require_arm=p["require_arm"], **{k: p[k] for k in names})


def _std(cov, i: int) -> float:
    v = cov[i * 9]   # diagonal element (i, i) of a row-major 8x8
    return math.sqrt(v) if v >= 0.0 else math.inf


class SupervisorNode(Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        p = declare_parameters(self, PARAMS, yaml_defaults(package_config("bike_supervisor",
                                                                          "supervisor.yaml"),
                                                           NODE_NAME),
                               read_only=True)   # the core is configured once, at start
        try:
            cfg = _config(p)
        except SupervisorError as exc:
            raise ParameterError(f"supervisor parameters refused: {exc}") from exc
        self.p = p
        if p["lockstep"]:
            clock = self.get_clock()

            def now() -> float:
                return clock.now().nanoseconds * 1e-9
        else:
            now = time.monotonic
        self._now = now
        self.core = Supervisor(cfg, now=now())
        self.pub_status = self.create_publisher(SupervisorStatus, topics.SUPERVISOR_STATUS,
                                                DEFAULT_PUB_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                              DEFAULT_PUB_QOS)
        c = self.core
        # IMU and encoders: only their arrival matters here, so they are taken raw (no
        # deserialisation: it was most of this node's CPU at 100 Hz each)
        self._state_dropped = False     # lockstep: the ride goes on without the estimator
        self._imu_grid: int | None = None   # lockstep: the newest IMU stamp on the grid
        self._answered = 0                  # lockstep: the newest stamp a status answered
        if p["lockstep"]:   # its stamps: without the estimator they pace the statuses
            from std_msgs.msg import String

            self.create_subscription(Imu, topics.IMU, self.on_imu, SENSOR_QOS)
            self.create_subscription(String, topics.LOCKSTEP_DROPPED, self.on_dropped,
                                     LATCHED_QOS)
        else:
            self.create_subscription(Imu, topics.IMU, lambda m: c.on_imu(now()), SENSOR_QOS,
                                     raw=True)
        self.create_subscription(JointState, topics.JOINT_STATES, lambda m: c.on_joints(now()),
                                 SENSOR_QOS, raw=True)
        self.create_subscription(NavSatFix, topics.GNSS, self.on_gnss, SENSOR_QOS)
        self.create_subscription(BikeState, topics.STATE, self.on_state, CONTROL_QOS)
        self.create_subscription(MpcStatus, topics.MPC_STATUS, self.on_mpc_status, DEFAULT_QOS)
        self.create_subscription(BalanceStatus, topics.BALANCE_STATUS, self.on_balance_status,
                                 DEFAULT_QOS)
        self.create_subscription(PlantStatus, topics.PLANT_STATUS, self.on_plant_status,
                                 DEFAULT_QOS)
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self.on_diag, DEFAULT_QOS)
        self.create_service(Trigger, "~/estop", self.on_estop)
        self.create_service(Trigger, "~/arm", self.on_arm)
        # this supervisor's session: the consumers follow one (bike_common.command_gate)
        self.session = int.from_bytes(os.urandom(4), "little") or 1
        if p["operator_release"]:
            self.create_service(Trigger, "~/release_estop", self.on_release)
        self._msg = SupervisorStatus()
        self._msg.header.frame_id = topics.BASE_FRAME
        self._logged_mode = STARTUP
        self._advisories_logged = 0
        self._said_waiting = False
        self._grid_ns = int(round(1e9 / p["rate_hz"]))
        if not p["lockstep"]:
            self.create_timer(1.0 / p["rate_hz"], self.on_tick)
        self.create_timer(1.0, self.publish_diagnostics)
        self.get_logger().info(f"supervisor at {p['rate_hz']:g} Hz: STARTUP until every input "
                               "is fresh and the estimate has converged")

    # ------------------------------------------------------------------ inputs
    def on_mpc_status(self, m: MpcStatus) -> None:
        t = self._now()
        self.core.on_mpc_status(t, m.status, m.cross_track_error)
        self.core.on_refusals(t, "mpc", m.rejected_states)

    def on_balance_status(self, m: BalanceStatus) -> None:
        t = self._now()
        self.core.on_balance_status(t, m.state)
        self.core.on_refusals(t, "balance", m.rejected_nan)

    def on_plant_status(self, m: PlantStatus) -> None:
        t = self._now()
        self.core.on_plant_status(t, m.fallen)
        self.core.on_refusals(t, "plant", m.commands_refused)

    def on_gnss(self, msg: NavSatFix) -> None:
        self.core.on_gnss(self._now(), msg.status.status >= NavSatStatus.STATUS_FIX)

    def on_state(self, msg: BikeState) -> None:
        cov = msg.covariance
        pos = max(_std(cov, 0), _std(cov, 1))
        lean = _std(cov, 4)
        if not self.core.on_state(self._now(), msg.valid, msg.v, pos, lean, msg.fallen):
            self.get_logger().warn("rejected /bike/state with NaN/Inf speed or covariance",
                                   throttle_duration_sec=1.0)
        if self.p["lockstep"]:
            ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            if ns % self._grid_ns == 0:    # a status answers each state on the rate's grid
                self.on_tick(msg.header.stamp)

    def on_imu(self, msg: Imu) -> None:
        """Lockstep: an IMU sample; without the estimator one on the grid gets the status
        that a state of its stamp would have had (bike_common.lockstep)."""
        self.core.on_imu(self._now())
        ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if ns % self._grid_ns == 0:
            self._imu_grid = ns
            if self._state_dropped:
                self.on_tick(msg.header.stamp)

    def on_dropped(self, msg) -> None:
        """Lockstep: the plant goes on without these nodes: without the estimator the IMU
        samples on the grid are answered (from the first after the hold, whenever this
        arrives: the plant waits for it)."""
        if ("estimator_node" in lockstep_grid.dropped_nodes(msg.data)
                and not self._state_dropped):
            self._state_dropped = True
            self.get_logger().warn("lockstep: the ride goes on without estimator_node: the "
                                   "IMU samples on the grid are answered")
            if self._imu_grid is not None and self._imu_grid > self._answered:
                from builtin_interfaces.msg import Time as TimeMsg

                sec, nsec = divmod(self._imu_grid, 1_000_000_000)
                self.on_tick(TimeMsg(sec=sec, nanosec=nsec))

    def on_diag(self, msg: DiagnosticArray) -> None:
        now = None if self.p["lockstep"] else self._now()   # see diag_timeout_s
        for s in msg.status:
            if s.hardware_id != NODE_NAME:
                self.core.on_diagnostic(s.hardware_id, s.level[0] if isinstance(
                    s.level, (bytes, bytearray)) else int(s.level), now)

    def on_estop(self, request, response):
        self.core.request_estop()
        self.get_logger().error("e-stop requested through ~/estop")
        response.success, response.message = True, "e-stop requested"
        return response

    def on_arm(self, request, response):
        ok, what = self.core.arm(self._now())
        if ok:   # (one severity per logging call site: rclpy refuses a change)
            self.get_logger().warn(f"operator arm: {what}")
        else:
            self.get_logger().error(f"operator arm: {what}")
        response.success, response.message = ok, what
        return response

    def on_release(self, request, response):
        ok = self.core.release_estop()
        response.success = ok
        response.message = "e-stop released: STOPPED" if ok else "not released (not in ESTOP " \
            "or a fatal reason holds)"
        self.get_logger().warn(f"operator e-stop release: {response.message}")
        return response

    # ------------------------------------------------------------------ output
    def on_tick(self, stamp=None) -> None:
        """One status: of the node clock now, or in lockstep of the state stamped ``stamp``
        (its age clock is that stamp, and the status carries it)."""
        if stamp is None:
            snap = self.core.tick(self._now())
            stamp = self.get_clock().now().to_msg()
        else:
            snap = self.core.tick(stamp.sec + stamp.nanosec * 1e-9)
            self._answered = stamp.sec * 1_000_000_000 + stamp.nanosec
        m = self._msg
        m.header.stamp = stamp
        m.mode = snap.mode
        m.mode_name = snap.mode_name
        m.reasons = list(snap.reasons)
        m.speed_limit = snap.speed_limit
        m.lean_setpoint_limit = snap.lean_limit
        m.time_in_mode = snap.time_in_mode
        m.transitions = snap.transitions
        m.degraded_entries = snap.degraded_entries
        m.inputs_stale = snap.inputs_stale
        m.rejected_inputs = snap.rejected_inputs
        m.session = self.session
        m.arm_seq = snap.arm_seq
        self.pub_status.publish(m)
        waiting = "waiting_for_arm" in snap.reasons
        if waiting and not self._said_waiting:
            self.get_logger().warn("ready: waiting for the operator's arm (~/arm, bike arm)")
        self._said_waiting = waiting
        onsets = self.core.advisory_history
        while self._advisories_logged < len(onsets):
            self.get_logger().warn(f"advisory: {onsets[self._advisories_logged][1]}")
            self._advisories_logged += 1
        if snap.mode != self._logged_mode:
            self._logged_mode = snap.mode
            t, name, reason = self.core.history[-1]
            text = f"mode {name} ({reason}); reasons {list(snap.reasons)}"
            if snap.mode in (TRACKING, STOPPED):
                self.get_logger().info(text)
            elif snap.mode in (STOPPING, ESTOP):
                self.get_logger().error(text)
            else:
                self.get_logger().warn(text)
            self.publish_diagnostics()

    def publish_diagnostics(self) -> None:
        c = self.core
        level = {TRACKING: OK, STARTUP: WARN}.get(c.mode, ERROR if c.mode in
                                                  (STOPPING, STOPPED, ESTOP) else WARN)
        self.pub_diag.publish(diagnostic_array(self, level, c.history[-1][1], {
            "reasons": ",".join(c.reasons), "speed_limit_m_s": f"{c.speed_limit:.3f}",
            "lean_limit_rad": f"{c.lean_limit:.4f}", "transitions": c.transitions,
            "inputs_stale": c.inputs_stale, "rejected_inputs": c.rejected_inputs}))

    def on_shutdown(self) -> None:
        c = self.core
        t0 = c.history[0][0]
        summary = {"modes": [[round(t - t0, 3), name, reason] for t, name, reason in c.history],
                   "advisories": [[round(t - t0, 3), r] for t, r in c.advisory_history],
                   "transitions": c.transitions, "inputs_stale": c.inputs_stale,
                   "rejected_inputs": c.rejected_inputs}
        print("supervisor summary " + json.dumps(summary), flush=True)


def main(args=None):
    sys.exit(run_node(SupervisorNode, args))


if __name__ == "__main__":
    main()
