"""``mpc_node``: the 10 Hz path-tracking MPC on the graph (thin wrapper of :class:`MpcTracker`).

Subscribes /bike/state (BikeState, CONTROL_QOS), /bike/reference_path (nav_msgs/Path,
LATCHED_QOS) and, optionally, /bike/balance/status (PID states for the model, Eq. 17);
publishes /bike/tracking_cmd every cycle once it has a valid path and a fresh valid state,
/bike/mpc/status every cycle (also NO_PATH / NO_STATE cycles), /bike/mpc/prediction after a
solve and /diagnostics at 1 Hz. The loop is a timer on the node clock (ROS time: works with
``use_sim_time``). See docs/mpc.md, section "Node".

Why over 300 lines: about 20 declared parameters with ranges (the MPC configuration a node
can set), the path and state validation with throttled, counted rejections, and the status and
diagnostics messages; the computation is the tracker's and the reference's
(:mod:`bike_mpc.tracker`, :mod:`bike_mpc.reference`).
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Duration, Time

from bike_common import topics
from bike_common.command_gate import DEGRADED, MODE_NAMES, STOPPING, TRACKING
from bike_common.node import (
    CONTROL_PUB_QOS,
    CONTROL_QOS,
    DEFAULT_PUB_QOS,
    DEFAULT_QOS,
    ERROR,
    LATCHED_QOS,
    OK,
    WARN,
    NanFault,
    ParameterError,
    ParamSpec,
    all_finite,
    declare_parameters,
    diagnostic_array,
    run_node,
    stamp_to_ns,
    stamp_to_sec,
    take_before,
)
from bike_common.param_guard import MOVING_SPEED, MPC_GUARDS, refusal
from bike_mpc.config import MpcConfigError, config_from_dict, load_config
from bike_mpc.state import MpcState, pid_model_states
from bike_mpc.tracker import STATUSES, MpcTracker
from bike_msgs.msg import (
    BalanceStatus,
    BikeState,
    MpcStatus,
    SupervisorStatus,
    TrackingCommand,
)

NODE_NAME = "mpc_node"

#: Every parameter. The MPC's defaults are those of its core configuration: the ``setup``
#: parameter's file (:mod:`bike_model.setup_file`: its ``mpc`` section over
#: :class:`bike_mpc.config.MpcConfig`, the PID gains its model predicts from its ``balance``
#: section, the nominal bike from ``model_params``), or the core file ``mpc_config`` when one
#: is given; a value given explicitly (``-p``, a parameter file) wins. The table's own
#: defaults below are MpcConfig's (Table III).
PARAMS = (
    ParamSpec("setup", "paper", "the controller setup whose MPC section, balance gains and "
              "nominal bike are this node's defaults: paper, paper-literal, improved or a setup "
              "YAML file"),
    ParamSpec("speed_kmh", 14.0, "nominal speed [km/h]: linearisation speed of Eq. 21 (model "
              "rebuilt on change), u_r and centre of the speed bounds", 1.0, 40.0),
    ParamSpec("Hp", 10, "prediction horizon [samples]", 1, 50),
    ParamSpec("Hu", 4, "control horizon [samples] (<= Hp)", 1, 50),
    ParamSpec("q_weights", [5.0, 10.0, 5.0, 10.0, 0.0],
              "Q diagonal on y - r, y = [psi, x, y, phi, delta] (5 floats >= 0)"),
    ParamSpec("r_weights", [0.0, 0.0], "R diagonal on u - u_r, u = [v, phi*] (2 floats >= 0)"),
    ParamSpec("s_weights", [0.1, 0.1], "S diagonal on du (2 floats >= 0)"),
    ParamSpec("v_min_factor", 0.5, "speed command >= v_min_factor * nominal speed", 0.05, 1.0),
    ParamSpec("v_max_factor", 1.5, "speed command <= v_max_factor * nominal speed", 1.0, 3.0),
    ParamSpec("phi_ref_max", math.pi / 6, "|lean setpoint| bound [rad]", 0.01, 1.0),
    ParamSpec("dv_max", 0.2, "|speed move| per sample [m/s]", 0.001, 5.0),
    ParamSpec("dphi_ref_max", math.pi / 3, "|lean-setpoint move| per sample [rad]", 0.001, 2.0),
    ParamSpec("reference_mode", "time", "'time' (paper: one reference point per cycle) or "
              "'nearest' (nearest point + lookahead)"),
    ParamSpec("goal_radius", 1.0, "goal reached within this distance of the final point [m]",
              0.05, 20.0),
    ParamSpec("laps", 1, "laps of a closed path that make the run (0: endless)", 0, 1000),
    ParamSpec("require_supervisor", False, "command nothing (STANDBY) until a supervisor "
              "status says TRACKING; with a supervisor seen, act only in TRACKING, DEGRADED "
              "and STOPPING (docs/safety.md)"),
    ParamSpec("supervisor_timeout_s", 0.2, "a supervisor status older than this counts as "
              "none (STANDBY once a supervisor has been seen or is required) [s]", 0.05, 5.0),
    ParamSpec("max_failures", 3, "consecutive solver failures before the safe command", 1, 100),
    ParamSpec("state_timeout_s", 0.5, "a state older than this is stale: NO_STATE, nothing "
              "commanded [s]", 0.02, 10.0),
    ParamSpec("use_balance_status", True, "PID states e1, e2 of the model from "
              "/bike/balance/status when fresh (else the quasi-static values)"),
    ParamSpec("balance_timeout_s", 0.1, "/bike/balance/status older than this is ignored [s]",
              0.005, 5.0),
    ParamSpec("lockstep", False, "the graph runs in lockstep (bike run --lockstep, "
              "use_sim_time): the cycle runs on each state stamped on the Ts grid and answers "
              "it (its status stamped with the state's stamp), OSQP has no wall-clock limit, "
              "and the supervisor's age is node-clock time"),
    ParamSpec("params_file", "", "bike parameter YAML (empty: the setup's nominal bike)"),
    ParamSpec("mpc_config", "", "MPC core YAML used instead of the setup's mpc section "
              "(empty: the setup's)"),
)

#: parameters whose change rebuilds the tracker (speed_kmh is applied in place)
_REBUILD = {"Hp", "Hu", "q_weights", "r_weights", "s_weights", "v_min_factor",
            "v_max_factor", "phi_ref_max", "dv_max", "dphi_ref_max", "reference_mode",
            "goal_radius", "max_failures", "laps"}
_READ_ONLY = {"setup", "lockstep", "params_file", "mpc_config"}

_MODES = {"solved": TrackingCommand.MODE_TRACKING, "fallback": TrackingCommand.MODE_FALLBACK,
          "safe_stop": TrackingCommand.MODE_FALLBACK, "goal": TrackingCommand.MODE_STOP,
          "no_state": TrackingCommand.MODE_FALLBACK}
_THROTTLE_S = 2.0


class PathError(ValueError):
    """A reference path was rejected (message: the reason, one line)."""


def parse_path(msg: Path) -> tuple[np.ndarray, np.ndarray, bool]:
    """``(points [psi, x, y] (M, 3), stamps (M,), closed)`` of a /bike/reference_path.

    Raises
    ------
    PathError
        Fewer than two poses, NaN/Inf, repeated consecutive poses, wrong frame.
    """
    n = len(msg.poses)
    if n < 2:
        raise PathError(f"{n} pose(s), at least 2 are needed")
    frame = msg.header.frame_id
    if frame not in ("", topics.MAP_FRAME):
        raise PathError(f"frame '{frame}', expected '{topics.MAP_FRAME}'")
    pts = np.empty((n, 3))
    stamps = np.empty(n)
    for i, ps in enumerate(msg.poses):
        q, p = ps.pose.orientation, ps.pose.position
        if not all_finite(q.x, q.y, q.z, q.w, p.x, p.y):
            raise PathError(f"pose {i} has NaN/Inf")
        if q.x == q.y == q.z == q.w == 0.0:
            raise PathError(f"pose {i} has a zero quaternion")
        pts[i, 0] = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
        pts[i, 1], pts[i, 2] = p.x, p.y
        stamps[i] = stamp_to_sec(ps.header.stamp)
    seg = np.hypot(np.diff(pts[:, 1]), np.diff(pts[:, 2]))
    rep = np.flatnonzero(seg < 1e-6)
    if rep.size:
        raise PathError(f"{rep.size} repeated consecutive pose(s) (first at pose {rep[0]}); "
                        "poses must be one every v*Ts")
    closed = n >= 3 and math.hypot(*(pts[-1, 1:] - pts[0, 1:])) < 1e-6
    if closed and n < 4:
        raise PathError("closed path with fewer than 3 distinct poses")
    return pts, stamps, closed


class MpcNode(Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        _coerce_int_overrides(self, PARAMS)
        specs = tuple(ParamSpec(s.name, s.default, s.description, s.min, s.max,
                                read_only=s.name in _READ_ONLY) for s in PARAMS)
        # the setup and the core file first: they give the other parameters their defaults
        setup = declare_parameters(self, specs[:1])["setup"]
        core = declare_parameters(self, [sp for sp in specs if sp.name == "mpc_config"])
        self.base_cfg, self.gains, nominal = setup_core(setup, core["mpc_config"])
        self.lockstep = bool(declare_parameters(
            self, [sp for sp in specs if sp.name == "lockstep"])["lockstep"])
        if self.lockstep:
            from dataclasses import replace

            # OSQP's wall-clock limit would make a lockstep ride depend on the host's load
            self.base_cfg = replace(self.base_cfg, time_limit=0.0)
        self.p = declare_parameters(self, specs, node_defaults(self.base_cfg))
        try:
            self.cfg = self._config(self.p)
        except MpcConfigError as exc:
            raise ParameterError(f"MPC configuration refused: {exc}") from exc
        self.bike_params = nominal
        if self.p["params_file"]:
            from bike_model.params import ParamsError, load_params

            try:
                self.bike_params = load_params(self.p["params_file"])
            except ParamsError as exc:
                raise ParameterError(f"params_file: {exc}") from exc
        self.trk = MpcTracker(self.bike_params, self.gains, config=self.cfg)

        # path and state
        self.path_pts: np.ndarray | None = None
        self.path_closed = False
        self.path_count = 0
        self.lap_len = 0.0
        self.anchor_pending = False
        self.state: BikeState | None = None
        self.state_rx: Time | None = None
        self.balance: BalanceStatus | None = None
        self.balance_rx: Time | None = None
        # counters
        self.rejected_states = 0
        self.rejected_paths = 0
        self.invalid_states = 0
        self.last_path_error = ""
        self.path_log_t: Time | None = None
        self.cycles = 0
        self.commands = 0
        self.status_counts = dict.fromkeys(STATUSES, 0)
        self.last_progress = 0.0
        self.last_status = "no_path"
        self.goal_logged = False

        self.pub_cmd = self.create_publisher(TrackingCommand, topics.TRACKING_CMD, CONTROL_PUB_QOS)
        self.pub_status = self.create_publisher(MpcStatus, topics.MPC_STATUS, DEFAULT_PUB_QOS)
        self.pub_pred = self.create_publisher(Path, topics.MPC_PREDICTION, DEFAULT_PUB_QOS)
        self.nan_fault = NanFault(self)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, DEFAULT_PUB_QOS)
        self.create_subscription(BikeState, topics.STATE, self.on_state, CONTROL_QOS)
        self.create_subscription(Path, topics.REFERENCE_PATH, self.on_path, LATCHED_QOS)
        self.create_subscription(BalanceStatus, topics.BALANCE_STATUS, self.on_balance,
                                 DEFAULT_QOS)
        self.create_subscription(SupervisorStatus, topics.SUPERVISOR_STATUS,
                                 self.on_supervisor, DEFAULT_QOS)
        self.sup_mode: int | None = None
        self.sup_lean_limit = math.inf
        self.sup_rx: float | None = None   # time.monotonic() of the newest status
        self._sup_pending: list = []       # lockstep: statuses not applied yet
        self._ls_now = 0.0                 # lockstep: stamp of the state being answered
        self._ls_cycled: int | None = None  # lockstep: the last state answered ...
        self._ls_answer: list = []          # ... and the answer (command, status)
        self.cleared = False               # the supervisor has let the MPC act once
        self._start_p = dict(self.p)   # what the guards compare a mid-ride change with
        self.params_refused = 0
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self._grid_ns = int(round(self.cfg.Ts * 1e9))
        if not self.lockstep:
            self.create_timer(self.cfg.Ts, self.on_cycle)
        self.create_timer(1.0, self.on_diag)
        self.get_logger().info(
            f"MPC at {self.p['speed_kmh']:.1f} km/h, Ts {self.cfg.Ts} s, Hp {self.cfg.Hp}, "
            f"Hu {self.cfg.Hu}, reference '{self.cfg.reference_mode}'; waiting for "
            f"{topics.REFERENCE_PATH} and {topics.STATE}")

    # ------------------------------------------------------------------ configuration
    def _config(self, p: dict):
        return config_from_dict({
            "nominal_speed": p["speed_kmh"] / 3.6, "Hp": p["Hp"], "Hu": p["Hu"],
            "Q": list(p["q_weights"]), "R": list(p["r_weights"]), "S": list(p["s_weights"]),
            "v_min_factor": p["v_min_factor"], "v_max_factor": p["v_max_factor"],
            "phi_ref_max": p["phi_ref_max"],
            "du_min": [-p["dv_max"], -p["dphi_ref_max"]],
            "du_max": [p["dv_max"], p["dphi_ref_max"]],
            "reference_mode": p["reference_mode"], "goal_radius": p["goal_radius"],
            "max_failures": p["max_failures"],
        }, self.base_cfg)

    def on_set_parameters(self, params) -> SetParametersResult:
        new = dict(self.p)
        moving = self.state is not None and math.isfinite(self.state.v) and \
            abs(self.state.v) > MOVING_SPEED
        for prm in params:
            if prm.name in _READ_ONLY:
                return SetParametersResult(successful=False, reason=f"{prm.name} is read-only")
            why = refusal(MPC_GUARDS, prm.name, prm.value, self._start_p, moving)
            if why:
                self.params_refused += 1
                self.get_logger().warn(why)
                return SetParametersResult(successful=False, reason=why)
            new[prm.name] = prm.value
        changed = {k for k in new if new[k] != self.p.get(k)}
        if not changed:
            return SetParametersResult(successful=True)
        try:
            cfg = self._config(new)
        except MpcConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        try:
            if changed & _REBUILD:
                trk = MpcTracker(self.bike_params, self.gains, config=cfg)
                self.trk, self.p = trk, new
                if self.path_pts is not None:
                    self._install_path()
                self.get_logger().info(f"parameters {sorted(changed)} changed: tracker rebuilt, "
                                       "time index re-anchored at the nearest point")
            elif "speed_kmh" in changed:
                ref = self.trk.reference
                keep = (ref.t0, ref.last_index) if ref is not None else None
                self.trk.set_nominal_speed(new["speed_kmh"] / 3.6)
                if keep is not None and self.trk.reference is not None:
                    # the path's points are used as given (spacing fixed by the publisher):
                    # keep the time index where it was
                    self.trk.reference.t0, self.trk.reference.last_index = keep
                self.p = new
                self.get_logger().info(f"nominal speed {new['speed_kmh']:.1f} km/h: model "
                                       "Eq. 21 rebuilt")
            else:
                self.p = new
        except (ValueError, MpcConfigError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.cfg = self.trk.config
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ inputs
    def on_state(self, msg: BikeState) -> None:
        ns = stamp_to_ns(msg.header.stamp)
        if self.lockstep:
            self._ls_now = ns * 1e-9
            self._sup_before(ns)
            if ns % self._grid_ns == 0 and ns == self._ls_cycled:
                # the same state again (the plant re-sent its tick): the same answer again
                for m in self._ls_answer:
                    (self.pub_cmd if isinstance(m, TrackingCommand) else self.pub_status).publish(m)
                return
        self._take_state(msg)
        if self.lockstep and ns % self._grid_ns == 0:   # an MPC sample: answer it
            self._ls_cycled, self._ls_answer = ns, []
            self.on_cycle(Time(nanoseconds=ns, clock_type=self.get_clock().clock_type))

    def _take_state(self, msg: BikeState) -> None:
        if not msg.valid:
            self.invalid_states += 1
            return
        if not all_finite(msg.x, msg.y, msg.psi, msg.v, msg.phi, msg.phi_dot, msg.delta,
                          msg.delta_dot):
            self.rejected_states += 1
            self.get_logger().warn(
                f"rejected /bike/state with NaN/Inf (total {self.rejected_states}); "
                "using the last valid state", throttle_duration_sec=_THROTTLE_S)
            return
        if abs(msg.phi) > 0.5 * math.pi or abs(msg.delta) > 0.5 * math.pi or abs(msg.v) > 100.0:
            # finite but impossible (a diverged filter): it must not steer the plan, nor set
            # the reference's time origin on the first state
            self.rejected_states += 1
            self.get_logger().warn(
                f"rejected /bike/state out of range (lean {math.degrees(msg.phi):.0f} deg, "
                f"steer {math.degrees(msg.delta):.0f} deg, v {msg.v:.1f} m/s; total "
                f"{self.rejected_states}); using the last valid state",
                throttle_duration_sec=_THROTTLE_S)
            return
        self.state = msg
        self.state_rx = self.get_clock().now()

    def on_balance(self, msg: BalanceStatus) -> None:
        if msg.state == BalanceStatus.STATE_OK and all_finite(msg.error, msg.i_term,
                                                              msg.d_term):
            self.balance = msg
            self.balance_rx = self.get_clock().now()

    def on_supervisor(self, msg: SupervisorStatus) -> None:
        if self.lockstep:
            # a status of the state stamped t applies from the next state on (the cycle of t
            # and the supervisor's status of t run side by side)
            self._sup_pending.append(msg)
            return
        self._apply_supervisor(msg, time.monotonic())

    def _apply_supervisor(self, msg: SupervisorStatus, rx: float) -> None:
        if msg.mode < len(MODE_NAMES) and msg.lean_setpoint_limit >= 0.0:
            self.sup_mode = int(msg.mode)
            self.sup_lean_limit = float(msg.lean_setpoint_limit)
            self.sup_rx = rx

    def _sup_before(self, state_ns: int) -> None:
        """Lockstep: apply the supervisor statuses stamped before the state ``state_ns``."""
        for m in take_before(self._sup_pending, state_ns):
            self._apply_supervisor(m, stamp_to_ns(m.header.stamp) * 1e-9)

    def _sup_now(self) -> float:
        """The supervisor status's age clock: monotonic; in lockstep the state's stamp."""
        if self.lockstep:
            return self._ls_now
        return time.monotonic()

    def standby(self) -> str:
        """Why the MPC must not act now ("" when it may): the supervisor's mode, a monotonic
        age, so a ROS-clock step does not matter."""
        if self.sup_rx is None:
            return "no supervisor status yet" if self.p["require_supervisor"] else ""
        if self._sup_now() - self.sup_rx > self.p["supervisor_timeout_s"]:
            return "supervisor status lost"
        if self.sup_mode in (TRACKING, DEGRADED) or (self.sup_mode == STOPPING and self.cleared):
            self.cleared = True
            return ""
        return f"supervisor in {MODE_NAMES[self.sup_mode]}"

    def on_path(self, msg: Path) -> None:
        try:
            pts, stamps, closed = parse_path(msg)
        except PathError as exc:
            self.rejected_paths += 1
            now = self.get_clock().now()
            # throttled per reason: a repeated bad path is logged every _THROTTLE_S, a new
            # reason at once
            repeat = (str(exc) == self.last_path_error and self.path_log_t is not None
                      and (now - self.path_log_t).nanoseconds * 1e-9 < _THROTTLE_S)
            self.last_path_error = str(exc)
            if not repeat:
                self.path_log_t = now
                kept = "keeping the previous path" if self.path_pts is not None else "no path"
                self.get_logger().error(f"rejected {topics.REFERENCE_PATH}: {exc} (total "
                                        f"{self.rejected_paths}); {kept}")
            return
        self.path_pts, self.path_closed = pts, closed
        self.path_count += 1
        self._install_path()
        spacing = float(np.median(np.hypot(np.diff(pts[:, 1]), np.diff(pts[:, 2]))))
        expect = self.trk.nominal_speed * self.cfg.Ts
        self.get_logger().info(
            f"path {self.path_count}: {len(pts)} poses, {self.lap_len:.1f} m, "
            f"{'closed' if closed else 'open'}, spacing {spacing:.3f} m")
        if abs(spacing - expect) > 0.1 * expect:
            self.get_logger().warn(
                f"path spacing {spacing:.3f} m differs from v*Ts = {expect:.3f} m: the "
                "reference moves at the path's speed, not at speed_kmh")
        dt = np.diff(stamps)
        if np.any(dt != 0.0) and abs(float(np.median(dt)) - self.cfg.Ts) > 0.01 * self.cfg.Ts:
            self.get_logger().warn(
                f"path pose stamps are {float(np.median(dt)):.3f} s apart, the MPC's Ts is "
                f"{self.cfg.Ts} s: one pose is used per MPC sample")

    def _install_path(self) -> None:
        self.trk.set_path(self.path_pts, closed=self.path_closed, laps=self.p["laps"])
        self.lap_len = self.trk.reference.lap_length
        self.anchor_pending = True
        self.goal_logged = False

    def _anchor(self, t: float, x: float, y: float) -> None:
        ref = self.trk.reference
        k = ref.anchor(t, x, y)
        self.anchor_pending = False
        self.get_logger().info(f"time origin: reference index {k} (nearest to the bike, "
                               f"{ref.arc_length(k):.2f} m along the path)")

    # ------------------------------------------------------------------ the cycle
    def on_cycle(self, now: Time | None = None) -> None:
        """One MPC cycle at ``now`` (the node clock; in lockstep the answered state's stamp)."""
        if now is None:
            now = self.get_clock().now()
        self.cycles += 1
        status = MpcStatus()
        status.header.stamp = now.to_msg()
        status.header.frame_id = topics.MAP_FRAME
        status.rejected_states = self.rejected_states
        status.rejected_paths = self.rejected_paths
        status.cost = status.cross_track_error = status.heading_error = math.nan
        status.progress = self.last_progress
        if self.path_pts is None:
            why = self.last_path_error and f" (last rejected: {self.last_path_error})"
            self._publish_status(status, "no_path", f"no valid path{why}")
            self.get_logger().warn(f"NO_PATH: no valid {topics.REFERENCE_PATH} yet{why}; "
                                   "nothing commanded", throttle_duration_sec=5.0)
            return
        age = None if self.state_rx is None else (now - self.state_rx).nanoseconds * 1e-9
        if age is None or age > self.p["state_timeout_s"]:
            why = ("no valid state yet" if age is None else f"state {age:.2f} s old")
            self._publish_status(status, "no_state", why)
            self.get_logger().warn(f"NO_STATE: {why} on {topics.STATE}; nothing commanded",
                                   throttle_duration_sec=5.0)
            return
        why = self.standby()
        if why:
            self._publish_status(status, "standby", why)
            self.get_logger().info(f"STANDBY: {why}; nothing commanded",
                                   throttle_duration_sec=5.0)
            return
        # the supervisor's lean limit is a bound of the QP (MpcQp.set_lean_limit)
        self.trk.set_lean_limit(self.sup_lean_limit if self.sup_rx is not None else math.inf)
        s = self.state
        t = now.nanoseconds * 1e-9
        if self.anchor_pending:
            self._anchor(t, s.x, s.y)
        e1 = e2 = None
        if (self.p["use_balance_status"] and self.balance is not None
                and (now - self.balance_rx).nanoseconds * 1e-9 <= self.p["balance_timeout_s"]):
            b = self.balance
            e1, e2 = pid_model_states(b.error, b.i_term, b.d_term, self.trk.gains)
        st = MpcState(x=s.x, y=s.y, psi=s.psi, phi=s.phi, phi_dot=s.phi_dot, delta=s.delta,
                      delta_dot=s.delta_dot, e1=e1, e2=e2, v=s.v)
        res = self.trk.step(st, t)
        if "interrupted" in str(res.solver_status):
            # OSQP catches SIGINT while it solves and reports "interrupted": the Ctrl-C or
            # SIGINT meant for this node would be lost, so shut down as rclpy would have
            raise KeyboardInterrupt

        v_cmd, phi_ref = res.v_cmd, res.phi_ref
        if not (math.isfinite(v_cmd) and math.isfinite(phi_ref)):  # the core never does this
            v_cmd, phi_ref = 0.0, 0.0
        cmd = TrackingCommand()
        cmd.header.stamp = status.header.stamp
        cmd.header.frame_id = topics.BASE_FRAME
        cmd.mode = _MODES.get(res.status, TrackingCommand.MODE_FALLBACK)
        cmd.speed = float(v_cmd) if res.status != "goal" else 0.0
        cmd.lean_setpoint = float(phi_ref)
        # the state it answers: in lockstep the grid state of this cycle (the state used may
        # be an older one when that grid state was refused, NaN or out of range, and the
        # plant, balance and the estimator match the answer by this stamp)
        cmd.state_stamp = now.to_msg() if self.lockstep else s.header.stamp
        if self.nan_fault.active():   # injected (bike faults run --fault nan:mpc_node)
            cmd.speed = cmd.lean_setpoint = math.nan
        self.pub_cmd.publish(cmd)
        if self.lockstep:
            self._ls_answer.append(cmd)
        self.commands += 1

        status.solver_status = res.solver_status
        status.iterations = int(res.iterations)
        status.solve_time = float(res.solve_time_s)
        status.cycle_time = float(res.cycle_time_s)
        status.cost = float(res.cost)
        status.cross_track_error = float(res.cross_track_m)
        status.heading_error = float(res.heading_err_rad)
        if res.ref_index >= 0:
            self.last_progress = self.trk.reference.arc_length(res.ref_index)
        status.progress = self.last_progress
        status.consecutive_failures = int(res.fallback_count)
        self._publish_status(status, res.status,
                             "goal reached" if res.status == "goal" else res.solver_status)
        if res.status == "goal" and not self.goal_logged:
            self.goal_logged = True
            self.get_logger().info(f"GOAL reached at {self.last_progress:.1f} m: stopping")
        elif res.status in ("fallback", "safe_stop"):
            self.get_logger().warn(
                f"solver failed ({res.solver_status}), {res.fallback_count} in a row: "
                f"{res.status}", throttle_duration_sec=_THROTTLE_S)
        if res.status == "solved" and len(res.predicted_xy):
            self._publish_prediction(now, res.predicted_xy)

    def _publish_status(self, status: MpcStatus, name: str, text: str) -> None:
        status.status = STATUSES.index(name)
        if not status.solver_status:
            status.solver_status = text
        self.status_counts[name] += 1
        self.last_status = name
        self.pub_status.publish(status)
        if self.lockstep:
            self._ls_answer.append(status)

    def _publish_prediction(self, now: Time, xy: np.ndarray) -> None:
        path = Path()
        path.header.stamp = now.to_msg()
        path.header.frame_id = topics.MAP_FRAME
        d = np.diff(xy, axis=0)
        head = np.arctan2(d[:, 1], d[:, 0]) if len(d) else np.zeros(0)
        head = np.append(head, head[-1] if len(head) else 0.0)
        for j, ((x, y), h) in enumerate(zip(xy, head, strict=True)):
            ps = PoseStamped()
            ps.header.frame_id = topics.MAP_FRAME
            ps.header.stamp = (now + Duration(nanoseconds=int(j * self.cfg.Ts * 1e9))).to_msg()
            ps.pose.position.x, ps.pose.position.y = float(x), float(y)
            ps.pose.orientation.z = math.sin(0.5 * h)
            ps.pose.orientation.w = math.cos(0.5 * h)
            path.poses.append(ps)
        self.pub_pred.publish(path)

    def on_diag(self) -> None:
        level = {"solved": OK, "goal": OK, "fallback": WARN, "no_path": WARN,
                 "no_state": WARN, "safe_stop": ERROR, "standby": OK}[self.last_status]
        self.pub_diag.publish(diagnostic_array(self, level, self.last_status, {
            "cycles": self.cycles, "commands": self.commands, "paths": self.path_count,
            "rejected_states": self.rejected_states, "rejected_paths": self.rejected_paths,
            "invalid_states": self.invalid_states, "progress_m": round(self.last_progress, 2),
            **{f"status_{k}": v for k, v in self.status_counts.items()}}))

    def on_shutdown(self) -> None:
        print(f"mpc_node: {self.cycles} cycles, {self.commands} commands, statuses "
              f"{self.status_counts}, rejected states {self.rejected_states}, rejected paths "
              f"{self.rejected_paths}, NaN fault {self.nan_fault.summary()}", file=sys.stderr)


def _coerce_int_overrides(node: Node, specs) -> None:
    """Accept ``-p speed_kmh:=14`` (an INTEGER on the command line) for a float parameter,
    and integer arrays for float-array parameters, by converting the override before it is
    declared (rclpy would refuse the type otherwise)."""
    overrides = getattr(node, "_parameter_overrides", None)
    if not isinstance(overrides, dict):
        return
    for spec in specs:
        ov = overrides.get(spec.name)
        if ov is None:
            continue
        if isinstance(spec.default, float) and ov.type_ == Parameter.Type.INTEGER:
            overrides[spec.name] = Parameter(spec.name, Parameter.Type.DOUBLE, float(ov.value))
        elif (isinstance(spec.default, list) and spec.default
              and isinstance(spec.default[0], float)
              and ov.type_ == Parameter.Type.INTEGER_ARRAY):
            overrides[spec.name] = Parameter(spec.name, Parameter.Type.DOUBLE_ARRAY,
                                             [float(v) for v in ov.value])


def setup_core(setup: str, mpc_config: str = ""):
    """``(core configuration, PID gains, nominal bike)`` of a setup: its mpc section over
    MpcConfig (its Whipple roll the nominal bike's), or the core file ``mpc_config``; the
    gains of its balance section over Table II; the nominal bike's point-mass parameters.
    ParameterError naming the file and the key when refused."""
    from dataclasses import replace

    from bike_model.linear import TABLE2_GAINS
    from bike_model.params import BikeParams
    from bike_model.setup_file import SetupFileError, read_setup
    from bike_model.whipple_params import bike_params_from_set, resolve

    try:
        data, source = read_setup(setup)
    except SetupFileError as exc:
        raise ParameterError(f"setup refused: {exc}") from exc
    try:
        if mpc_config:
            cfg = load_config(mpc_config)
        else:
            mpc = dict(data["mpc"])
            if "nominal_speed" in mpc or "roll_whipple_params" in mpc:
                raise MpcConfigError("nominal_speed and roll_whipple_params are not setup keys "
                                     "(speed_kmh, model_params)")
            cfg = config_from_dict({**mpc, "roll_whipple_params": data["model_params"]})
    except MpcConfigError as exc:
        where = mpc_config or f"{source}: mpc"
        raise ParameterError(f"MPC configuration refused: {where}: {exc}") from exc
    gains = dict(data["balance"].get("gains") or {})
    bad = set(gains) - {"Kp", "Ki", "Kd", "N"}
    if bad:
        raise ParameterError(f"setup refused: {source}: balance: unknown gains key(s) "
                             f"{sorted(bad)}")
    try:
        nominal = bike_params_from_set(resolve(data["model_params"]), BikeParams())
        g = replace(TABLE2_GAINS, **{k: float(v) for k, v in gains.items()})
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"setup refused: {source}: {exc}") from exc
    return cfg, g, nominal


def node_defaults(cfg) -> dict:
    """The node parameters a core configuration gives (no parameter overrides its file)."""
    return {"Hp": int(cfg.Hp), "Hu": int(cfg.Hu), "q_weights": [float(q) for q in cfg.Q],
            "r_weights": [float(r) for r in cfg.R], "s_weights": [float(x) for x in cfg.S],
            "v_min_factor": float(cfg.v_min_factor), "v_max_factor": float(cfg.v_max_factor),
            "phi_ref_max": float(cfg.phi_ref_max), "dv_max": float(cfg.du_max[0]),
            "dphi_ref_max": float(cfg.du_max[1]), "reference_mode": str(cfg.reference_mode),
            "goal_radius": float(cfg.goal_radius), "max_failures": int(cfg.max_failures)}


def main(args=None):
    sys.exit(run_node(MpcNode, args))


if __name__ == "__main__":
    main()
