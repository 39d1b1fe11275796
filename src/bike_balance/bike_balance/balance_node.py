"""``balance_node``: the 100 Hz balance PID on the graph (thin wrapper of :class:`BalanceLoop`).

Subscribes ``/bike/state`` (BikeState), ``/bike/tracking_cmd`` (TrackingCommand), ``/bike/imu``
(the fallback's lean filter, :mod:`bike_balance.imu_lean`) and ``/bike/supervisor/status`` (its
lean-setpoint limit, through :class:`bike_common.command_gate.CommandGate` on
``time.monotonic()``: 0, ramped, once a supervisor seen is missing for 200 ms), publishes
``/bike/cmd/steer_rate`` (SteerRateCommand), ``/bike/balance/status`` (BalanceStatus) and
``/diagnostics`` (1 Hz and on every change of state).

Timing (``trigger``, default ``event``): each used state is answered at once in its callback
(the command is published before anything else is done), and a timer at ``rate_hz`` is the
watchdog: once the newest used state is older than ``state_timeout_s`` it balances on the
IMU (STATE_FALLBACK, lean setpoint ramping to 0) and commands zero steer rate (``enable``
false) only when the IMU is lost too. With ``trigger:=timer`` the timer also runs the PID on
the newest state (the periodic design, for comparison; see docs/balance.md). With
``release_age_s`` > 0 (event trigger, wall time) the callback holds each command until its
state is that old, so commands leave at the sensor's period rather than with the chain's
varying latency. Ages are node-clock time
minus header stamps, so ``use_sim_time`` works. Nothing is published on /bike/cmd/steer_rate
before the first used state (the plant's launcher holds the bike until the first command).

Why over 300 lines: the two trigger designs and the command hold share one node, with about 25
declared parameters and their run-time change checks (gains may change while running, limits
only at start); the loop itself is :class:`bike_balance.balance_loop.BalanceLoop`.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import replace

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import Imu

from bike_balance.balance_loop import (
    STATE_ERROR,
    STATE_FALLBACK,
    STATE_NO_TRACKING,
    TRIGGERS,
    BalanceLoop,
    LoopConfig,
    StateSample,
)
from bike_balance.pid import (
    ANTI_WINDUP_MODES,
    DERIVATIVE_METHODS,
    BalanceInputError,
    BalanceLimits,
    BalanceOptions,
    BalancePid,
    Gains,
)
from bike_common import lockstep as lockstep_grid
from bike_common import topics
from bike_common.command_gate import CommandGate, GateConfig
from bike_common.latency import AgeStats, write_trace
from bike_common.node import (
    CONTROL_PUB_QOS,
    CONTROL_QOS,
    DEFAULT_PUB_QOS,
    DEFAULT_QOS,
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
    run_node,
    stamp_to_ns,
    take_before,
)
from bike_common.param_guard import BALANCE_GUARDS, MOVING_SPEED, refusal
from bike_msgs.msg import (
    BalanceStatus,
    BikeState,
    MpcStatus,
    SteerRateCommand,
    SupervisorStatus,
    TrackingCommand,
)

NODE_NAME = "balance_node"
#: Every parameter. The controller's defaults are the core's (Table II, the plant's limits:
#: :class:`bike_balance.pid.BalancePid`); the ``setup`` parameter's file
#: (:mod:`bike_model.setup_file`, its ``balance`` section and ``model_params``) replaces them,
#: and a value given explicitly (``-p``, a parameter file) wins over both.
_CORE = BalancePid.from_dict({}).node_params()
PARAMS = (
    ParamSpec("setup", "paper", "the controller setup whose balance section and nominal bike "
              "are this node's defaults: paper, paper-literal, improved or a setup YAML file",
              read_only=True),
    ParamSpec("Kp", _CORE["Kp"], "proportional gain [rad/s per rad] (Table II; <= 0, paper sign)",
              -1000.0, 0.0),
    ParamSpec("Ki", _CORE["Ki"], "integral gain [rad/s per rad s] (Table II; <= 0)", -1000.0, 0.0),
    ParamSpec("Kd", _CORE["Kd"], "derivative gain [rad/s per rad/s] (Table II; <= 0)", -200.0, 0.0),
    ParamSpec("N", _CORE["N"], "derivative filter bandwidth [rad/s] (Table II)", 1.0, 5000.0),
    ParamSpec("steer_rate_limit", _CORE["steer_rate_limit"],
              "max |steer rate| commanded [rad/s]", 0.1, 50.0),
    ParamSpec("steer_limit", _CORE["steer_limit"], "steer-angle stop max |delta| [rad]", 0.05,
              math.pi / 2),
    ParamSpec("steer_margin", _CORE["steer_margin"],
              "steer protection keeps |delta| <= steer_limit - margin "
              "[rad]", 0.0, 0.3),
    ParamSpec("steer_protection", True, "use the measured steer angle for the steer-angle "
              "protection"),
    ParamSpec("rate_hz", _CORE["rate_hz"],
              "watchdog (and timer-trigger) rate; nominal PID rate [Hz]",
              10.0, 1000.0),
    ParamSpec("derivative", _CORE["derivative"],
              "derivative-filter discretisation: lead, tustin, backward, "
              "ramp_invariant, or a pole in (-1, 1) as text"),
    ParamSpec("setpoint_weight_p", _CORE["setpoint_weight_p"],
              "b: P acts on b*phi_ref - phi [-]", 0.0, 1.0),
    ParamSpec("setpoint_weight_d", _CORE["setpoint_weight_d"],
              "c: D acts on c*phi_ref - phi [-] (0 = on measurement)",
              0.0, 1.0),
    ParamSpec("derivative_input", _CORE["derivative_input"],
              "D term input: lean (differences the measured lean) or "
              "lean_rate (the state's phi_dot, filtered)"),
    ParamSpec("setpoint_slew", _CORE["setpoint_slew"],
              "largest rate of the lean setpoint the PID acts on [rad/s] "
              "(0 = no limit)", 0.0, 10.0),
    ParamSpec("anti_windup", _CORE["anti_windup"],
              "anti-windup: conditional, back_calculation, none"),
    ParamSpec("tracking_time", _CORE["tracking_time"],
              "back-calculation time constant [s] (0 = sqrt(Kd/Ki))",
              0.0, 10.0),
    ParamSpec("state_timeout_s", 0.05, "a state further than this from the node clock is not "
              "used; this long without a used state: zero steer rate [s]", 0.005, 1.0),
    ParamSpec("tracking_timeout_s", 0.3, "a tracking command older than this is stale; the "
              "lean setpoint then ramps to zero [s]", 0.02, 10.0),
    ParamSpec("setpoint_ramp_rate", math.radians(10.0), "ramp rate of the lean setpoint to zero "
              "without tracking [rad/s]", 0.001, 10.0),
    ParamSpec("max_lean_setpoint", math.pi / 6, "|lean setpoint| is clamped to this [rad] "
              "(Table III)", 0.0, math.pi / 3),
    ParamSpec("trigger", "event", "when the PID runs: event (in the state callback) or timer "
              "(at rate_hz on the newest state)"),
    ParamSpec("latency_compensation", True, "feed the PID the lean predicted to the actuation "
              "instant: phi + phi_dot * (smoothed state age + actuation_delay_s)"),
    ParamSpec("actuation_delay_s", 0.003, "expected command publish -> motor delay [s]",
              0.0, 0.2),
    ParamSpec("max_compensation_s", 0.03, "cap of the prediction horizon [s]", 0.0, 0.2),
    ParamSpec("release_age_s", 0.0, "event trigger: hold each command until its state is this "
              "old, then publish (fixed delay instead of the chain's varying one; 0 = at once; "
              "off with use_sim_time) [s]", 0.0, 0.02),
    ParamSpec("diagnostics_rate_hz", 1.0, "/diagnostics rate [Hz]", 0.1, 10.0),
    ParamSpec("fallback", True, "state stale or invalid: balance on the IMU's lean (false: "
              "zero steer rate at once)"),
    ParamSpec("imu_timeout_s", 0.05, "no IMU sample this long: the fallback stops (zero steer "
              "rate) [s]", 0.005, 1.0),
    ParamSpec("imu_tau_s", 0.5, "time constant of the fallback's accelerometer correction [s]",
              0.01, 10.0),
    ParamSpec("model_params", "paper", "the nominal bike file (a Whipple parameter set: paper, "
              "benchmark or a YAML file): the IMU's mount unless given below"),
    ParamSpec("imu_position_up", math.nan, "the IMU's mount above the ground [m]: the "
              "fallback takes its swing off the accelerometer (NaN: the bike file's -imu_z)"),
    ParamSpec("lockstep", False, "the graph runs in lockstep (bike run --lockstep, "
              "use_sim_time): every state is answered (one the loop does not use with the "
              "command it holds), and the timeouts and the supervisor's age run on the node "
              "clock, not the monotonic one", read_only=True),
    ParamSpec("mpc_period_s", 0.1, "lockstep: the MPC's sample time; a state stamped on its "
              "grid is answered once the MPC has answered it (its command, or its status when "
              "it commands nothing), as the batch loop orders them [s]", 0.01, 1.0,
              read_only=True),
    ParamSpec("require_supervisor", False, "lean setpoint 0 (ramped) while no supervisor "
              "status arrives (else only once one has been seen)"),
    ParamSpec("supervisor_timeout_s", 0.2, "supervisor status missing this long: lean limit "
              "ramps to 0 [s]", 0.02, 5.0),
)
PARAM_NAMES = frozenset(s.name for s in PARAMS)
#: Changing these at runtime would need new timers: refused.
RESTART_ONLY = frozenset(("lockstep", "mpc_period_s", "rate_hz", "diagnostics_rate_hz",
                          "trigger", "release_age_s",
                          "imu_tau_s", "require_supervisor", "supervisor_timeout_s",
                          "model_params", "imu_position_up"))


def _setup_param(node) -> str:
    spec = PARAMS[0]
    return str(node.declare_parameter(spec.name, spec.default, spec.descriptor()).value)


def setup_defaults(setup: str) -> dict:
    """The parameter defaults a setup gives this node: its balance section (over the core's
    defaults) and its nominal bike; ParameterError naming the setup when it is refused."""
    from bike_model.setup_file import SetupFileError, read_setup

    try:
        data, source = read_setup(setup)
    except SetupFileError as exc:
        raise ParameterError(f"setup refused: {exc}") from exc
    try:
        out = BalancePid.from_dict(data["balance"]).node_params()
    except (BalanceInputError, TypeError, ValueError) as exc:
        raise ParameterError(f"setup refused: {source}: balance: {exc}") from exc
    out["model_params"] = data["model_params"]
    return out


def _derivative(text: str):
    text = str(text).strip()
    if text in DERIVATIVE_METHODS:
        return text
    try:
        return float(text)
    except ValueError:
        raise BalanceInputError(f"derivative must be one of {DERIVATIVE_METHODS} or a number in "
                                f"(-1, 1), got {text!r}") from None


def build(p: dict) -> tuple[BalancePid, LoopConfig]:
    """The PID and the loop settings from a parameter dict; BalanceInputError if invalid."""
    if p["anti_windup"] not in ANTI_WINDUP_MODES:
        raise BalanceInputError(f"anti_windup must be one of {ANTI_WINDUP_MODES}, "
                                f"got {p['anti_windup']!r}")
    if p["steer_margin"] >= p["steer_limit"]:
        raise BalanceInputError(f"steer_margin {p['steer_margin']} must be < steer_limit "
                                f"{p['steer_limit']}")
    Ts = 1.0 / p["rate_hz"]
    pid = BalancePid(
        Gains(p["Kp"], p["Ki"], p["Kd"], p["N"]),
        BalanceLimits(p["steer_rate_limit"], p["steer_limit"], p["steer_margin"]),
        BalanceOptions(Ts=Ts, derivative=_derivative(p["derivative"]),
                       setpoint_weight_p=p["setpoint_weight_p"],
                       setpoint_weight_d=p["setpoint_weight_d"], anti_windup=p["anti_windup"],
                       tracking_time=p["tracking_time"] or None,
                       derivative_input=p["derivative_input"],
                       setpoint_slew=p["setpoint_slew"] or None))
    if p["trigger"] not in TRIGGERS:
        raise BalanceInputError(f"trigger must be one of {TRIGGERS}, got {p['trigger']!r}")
    if p["release_age_s"] > 0.0 and p["trigger"] != "event":
        raise BalanceInputError("release_age_s applies to trigger event only (the timer "
                                "trigger publishes on its own period)")
    cfg = LoopConfig(Ts=Ts, state_timeout_s=p["state_timeout_s"],
                     tracking_timeout_s=p["tracking_timeout_s"],
                     setpoint_ramp_rate=p["setpoint_ramp_rate"],
                     max_lean_setpoint=p["max_lean_setpoint"],
                     steer_protection=p["steer_protection"], trigger=p["trigger"],
                     latency_compensation=p["latency_compensation"],
                     actuation_delay_s=p["actuation_delay_s"],
                     max_compensation_s=p["max_compensation_s"],
                     release_age_s=p["release_age_s"], fallback=p["fallback"],
                     imu_timeout_s=p["imu_timeout_s"], imu_tau_s=p["imu_tau_s"],
                     imu_height_m=_imu_height(p))
    return pid, cfg


def _imu_height(p: dict) -> float:
    up = p["imu_position_up"]
    if math.isfinite(up):
        return float(up)
    from bike_model.whipple_params import WhippleParamsError, resolve

    try:
        return -float(resolve(p["model_params"])["imu_z"])
    except WhippleParamsError as exc:
        raise BalanceInputError(f"model_params refused: {exc}") from None


_isfinite = math.isfinite
#: MPC statuses that come with a tracking command
_STATE_NAMES = {0: "OK", 1: "NO_TRACKING", 2: "ERROR", 3: "FALLBACK"}


class BalanceNode(Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        p = declare_parameters(self, PARAMS, setup_defaults(_setup_param(self)))
        if p["release_age_s"] > 0.0 and self.get_parameter("use_sim_time").value:
            self.get_logger().warn("release_age_s is wall time: off with use_sim_time")
            p["release_age_s"] = 0.0
        try:
            pid, cfg = build(p)
        except BalanceInputError as exc:
            raise ParameterError(f"balance_node parameters refused: {exc}") from exc
        self.p = p
        self.loop = BalanceLoop(pid, cfg)
        self._clock = self.get_clock()

        self.pub_cmd = self.create_publisher(SteerRateCommand, topics.STEER_RATE_CMD,
                                             CONTROL_PUB_QOS)
        self.pub_status = self.create_publisher(BalanceStatus, topics.BALANCE_STATUS,
                                                DEFAULT_PUB_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, DEFAULT_PUB_QOS)
        self.create_subscription(BikeState, topics.STATE, self.on_state, CONTROL_QOS)
        self.create_subscription(TrackingCommand, topics.TRACKING_CMD, self.on_tracking,
                                 CONTROL_QOS)
        self.create_subscription(Imu, topics.IMU, self.on_imu, SENSOR_QOS)
        self.create_subscription(SupervisorStatus, topics.SUPERVISOR_STATUS, self.on_supervisor,
                                 DEFAULT_QOS)
        self.lockstep = bool(p["lockstep"])
        self.held_answers = 0   # lockstep: states answered with the command held
        self._last_cmd = None
        self._mpc_ns = int(round(p["mpc_period_s"] * 1e9))
        self._mpc_answered: int | None = None   # stamp of the state the MPC answered last
        self._pending: BikeState | None = None  # a grid state waiting for the MPC's answer
        self._sup_pending: list = []    # lockstep: supervisor statuses not applied yet
        self._ls_now = 0.0              # lockstep: stamp of the newest state
        self._mpc_dropped = False   # lockstep: the ride goes on without the MPC (a kill)
        self._state_dropped = False  # ... without the estimator: each IMU sample answered
        self._imu_unanswered: int | None = None   # ... the newest such sample's stamp
        self._answered_ns = 0        # the newest state stamp a command answered
        self._ls_imu_ns: int | None = None     # lockstep: stamp of the newest IMU sample
        self._ls_state_wait: BikeState | None = None   # ... a state before its IMU sample
        if self.lockstep:
            from std_msgs.msg import String

            self.create_subscription(MpcStatus, topics.MPC_STATUS, self.on_mpc_status,
                                     CONTROL_QOS)
            self.create_subscription(String, topics.LOCKSTEP_DROPPED, self.on_dropped,
                                     LATCHED_QOS)
        self.gate = CommandGate(GateConfig(status_timeout_s=p["supervisor_timeout_s"],
                                           require_supervisor=p["require_supervisor"]),
                                now=self._gate_now(), max_lean=cfg.max_lean_setpoint)
        # reused messages: publish() serialises at once, so refilling them is safe
        self._cmd = SteerRateCommand()
        self._cmd.header.frame_id = topics.BASE_FRAME
        self._status = BalanceStatus()
        self._status.header.frame_id = topics.BASE_FRAME
        self.commands = 0
        self.commands_disabled = 0
        self.released_held = 0     # release_age_s: commands held to their release time
        self.released_late = 0     # ... computed after it (published at once)
        # latency budget (bike_common.latency): state age at callback entry / at publish
        self.age_entry = AgeStats()
        self.age_publish = AgeStats()
        self.speed_cmd = math.nan
        self._diag_mode: int | None = None
        self._diag_started = False
        self._start_p = dict(self.p)   # what the guards compare a mid-ride change with
        self.params_refused = 0
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.nan_fault = NanFault(self)
        self.create_timer(cfg.Ts, self.on_tick)
        self.create_timer(1.0 / p["diagnostics_rate_hz"], self.publish_diagnostics)
        self.get_logger().info(
            f"balance PID Kp={p['Kp']:g} Ki={p['Ki']:g} Kd={p['Kd']:g} N={p['N']:g}, "
            f"{p['rate_hz']:g} Hz, trigger {cfg.trigger}, state timeout "
            f"{cfg.state_timeout_s * 1e3:.0f} ms, tracking timeout "
            f"{cfg.tracking_timeout_s * 1e3:.0f} ms; waiting for a valid {topics.STATE}")

    # ------------------------------------------------------------------ clocks
    def _mono_ns(self) -> int | None:
        """The monotonic clock the loop ages on; None in lockstep (the node clock only: a
        host stall, which the lockstep plant waits out, is no timeout)."""
        return None if self.lockstep else time.monotonic_ns()

    def _gate_now(self) -> float:
        """The command gate's clock: monotonic; in lockstep the stamp of the newest state."""
        if self.lockstep:
            return self._ls_now
        return time.monotonic()

    # ------------------------------------------------------------------ callbacks
    def on_state(self, msg: BikeState) -> None:
        if self.lockstep:
            # the MPC answers every state on its grid, from the first on (the graph's
            # contract, bike_common.lockstep): such a state waits for that answer
            ns = stamp_to_ns(msg.header.stamp)
            if ns % self._mpc_ns == 0 and self._mpc_answered != ns and not self._mpc_dropped:
                self._pending = msg    # the MPC answers it first (its new lean setpoint)
                return
        self._on_state(msg)

    def _mpc_answer(self, state_ns: int) -> None:
        """The MPC has answered the state ``state_ns``: a grid state waiting for it goes on."""
        self._mpc_answered = state_ns
        msg = self._pending
        if msg is not None and stamp_to_ns(msg.header.stamp) == state_ns:
            self._pending = None
            self._on_state(msg)

    def on_dropped(self, msg) -> None:
        """Lockstep: the plant goes on without these nodes (bike_common.lockstep): a state
        waiting for the MPC's answer goes on; without the estimator each IMU sample is
        answered, from the first after the hold (whenever this arrives: a wait only delays)."""
        names = lockstep_grid.dropped_nodes(msg.data)
        if ("mpc_node" in names or "estimator_node" in names) and not self._mpc_dropped:
            self._mpc_dropped = True
            self.get_logger().warn("lockstep: the ride goes on without mpc_node")
            pending, self._pending = self._pending, None
            if pending is not None:
                self._on_state(pending)
        if "estimator_node" in names and not self._state_dropped:
            self._state_dropped = True
            self.get_logger().warn("lockstep: the ride goes on without estimator_node: each "
                                   "IMU sample is answered")
            if self._imu_unanswered is not None and self._imu_unanswered > self._answered_ns:
                self._answer_imu(self._imu_unanswered, time.perf_counter())

    def on_mpc_status(self, msg: MpcStatus) -> None:
        if not lockstep_grid.mpc_commands(msg.status):   # nothing commanded: nothing will come
            self._mpc_answer(stamp_to_ns(msg.header.stamp))

    def _on_state(self, msg: BikeState) -> None:
        t0 = time.perf_counter()
        if self.lockstep and not self._state_dropped:
            # a state is answered once its tick's IMU sample is in too (the fallback's input:
            # in that order on any host, whichever of the two topics delivers first)
            ns = stamp_to_ns(msg.header.stamp)
            if self._ls_imu_ns is None or self._ls_imu_ns < ns:
                self._ls_state_wait = msg
                return
        if self.lockstep:
            ns = stamp_to_ns(msg.header.stamp)
            self._ls_now = ns * 1e-9
            self._sup_before(ns)
        st = msg.header.stamp
        sample = StateSample(st.sec * 1_000_000_000 + st.nanosec, msg.phi, msg.delta,
                             msg.phi_dot)
        finite = (_isfinite(msg.phi_dot) and _isfinite(msg.delta_dot) and _isfinite(msg.v)
                  and _isfinite(msg.x) and _isfinite(msg.y) and _isfinite(msg.psi)
                  and _isfinite(msg.v_dot))
        # in lockstep the command answers the state at its own instant: the plant applies it
        # over the tick that starts there (the node clock may not have reached it yet)
        now_ns = sample.stamp_ns if self.lockstep else self._clock.now().nanoseconds
        self.age_entry.add((now_ns - sample.stamp_ns) * 1e-6, sample.stamp_ns)
        sample.v = msg.v
        mono = self._mono_ns()
        self.loop.lean_limit = self.gate.lean_limit_now(self._gate_now())
        cmd = self.loop.on_state(sample, now_ns, finite, msg.valid, msg.fallen, mono)
        if cmd is None and self.lockstep and not self._state_dropped:
            # refused or stale: past the state timeout the fallback answers this state, on
            # its tick's IMU sample, stamped with it (never a command of no stamp, which would
            # answer whichever tick it arrived in)
            fb = self.loop.on_imu_sample(sample.stamp_ns, None)
            if fb is not None:
                cmd = replace(fb, state_stamp_ns=sample.stamp_ns)
        if cmd is not None:
            if self.loop.cfg.release_age_s > 0.0:
                self._hold(sample.stamp_ns)
            self.publish_command(cmd, t0)
        elif self.lockstep and self._last_cmd is not None:
            # the lockstep plant waits for an answer of every state: the motor keeps the
            # command it has (what the plant does anyway), now stamped with this state
            self.held_answers += 1
            self.publish_command(replace(self._last_cmd, state_stamp_ns=sample.stamp_ns), t0)

    def _hold(self, stamp_ns: int) -> None:
        """Sleep until the release time of the command answering the state ``stamp_ns`` (at
        most ``release_age_s``: a stamp ahead of this node's clock is not waited for). The
        node has nothing else due within a few ms: the watchdog and the tracking command
        wait that long at most."""
        wait = (self.loop.release_ns(stamp_ns) - self._clock.now().nanoseconds) * 1e-9
        if wait > 0.0:
            time.sleep(min(wait, self.loop.cfg.release_age_s))
            self.released_held += 1
        else:
            self.released_late += 1

    def on_tracking(self, msg: TrackingCommand) -> None:
        st = msg.header.stamp
        if self.loop.on_tracking(msg.lean_setpoint, st.sec * 1_000_000_000 + st.nanosec,
                                 self._mono_ns()):
            self.speed_cmd = msg.speed
        else:
            self.get_logger().warn("tracking command with a NaN/Inf lean setpoint rejected",
                                   throttle_duration_sec=1.0)
        if self.lockstep:
            self._mpc_answer(stamp_to_ns(msg.state_stamp))

    def on_imu(self, msg: Imu) -> None:
        t0 = time.perf_counter()
        w, a = msg.angular_velocity, msg.linear_acceleration
        st = msg.header.stamp
        now, mono = self._clock.now().nanoseconds, self._mono_ns()
        ok = self.loop.on_imu((w.x, w.y, w.z), (a.x, a.y, a.z),
                              st.sec * 1_000_000_000 + st.nanosec, now, mono)
        if not ok:
            self.get_logger().warn("IMU sample with NaN/Inf rejected", throttle_duration_sec=1.0)
        if self.lockstep and not self._state_dropped:
            # the state of this stamp answers it (with the fallback's command if it must)
            self._ls_imu_ns = st.sec * 1_000_000_000 + st.nanosec
            self._imu_unanswered = self._ls_imu_ns
            waiting = self._ls_state_wait
            if waiting is not None and stamp_to_ns(waiting.header.stamp) <= self._ls_imu_ns:
                self._ls_state_wait = None
                self._on_state(waiting)
            return
        if not ok:
            return
        if self.lockstep:
            self._imu_unanswered = st.sec * 1_000_000_000 + st.nanosec
            if self._state_dropped:
                self._answer_imu(self._imu_unanswered, t0)
                return
        # in the fallback, the command answers the sample at once (BalanceLoop.on_imu_sample)
        self.loop.lean_limit = self.gate.lean_limit_now(self._gate_now())
        cmd = self.loop.on_imu_sample(now, mono)
        if cmd is not None:
            self.publish_command(cmd, t0)

    def _answer_imu(self, stamp_ns: int, t0: float) -> None:
        """Lockstep without the estimator: the IMU sample stamped ``stamp_ns`` answered on its
        own stamp (the fallback's command once the state is stale, else the command held),
        as the plant waits for it (bike_common.lockstep)."""
        self._imu_unanswered = None
        self._ls_now = stamp_ns * 1e-9
        self._sup_before(stamp_ns)
        self.loop.lean_limit = self.gate.lean_limit_now(self._gate_now())
        cmd = self.loop.on_imu_sample(stamp_ns, None)
        if cmd is None:
            cmd = self._last_cmd
            if cmd is None:
                return
            self.held_answers += 1
        self.publish_command(replace(cmd, state_stamp_ns=stamp_ns), t0)

    def on_supervisor(self, msg: SupervisorStatus) -> None:
        if self.lockstep:
            # a status of the state stamped t applies from the next state on (see mpc_node)
            self._sup_pending.append(msg)
            return
        self._apply_supervisor(msg, self._gate_now())

    def _sup_before(self, state_ns: int) -> None:
        for m in take_before(self._sup_pending, state_ns):
            self._apply_supervisor(m, stamp_to_ns(m.header.stamp) * 1e-9)

    def _apply_supervisor(self, msg: SupervisorStatus, now: float) -> None:
        if not self.gate.on_status(msg.mode, msg.speed_limit, msg.lean_setpoint_limit, now,
                                   msg.session, msg.arm_seq):
            self.get_logger().warn("supervisor status with a bad mode or limit, or of "
                                   "another supervisor session, rejected",
                                   throttle_duration_sec=1.0)

    def on_tick(self) -> None:
        if self.lockstep:
            # every answer is stamped: the states drive it (the fallback on their IMU
            # sample), without the estimator the IMU samples (_answer_imu)
            return
        t0 = time.perf_counter()
        mono = self._mono_ns()
        self.loop.lean_limit = self.gate.lean_limit_now(self._gate_now())
        cmd = self.loop.tick(self._clock.now().nanoseconds, mono)
        if cmd is not None:
            self.publish_command(cmd, t0)

    def publish_command(self, cmd, t0: float) -> None:
        now_ns = self._clock.now().nanoseconds
        m = self._cmd
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(now_ns, 1_000_000_000)
        m.steer_rate = cmd.steer_rate
        if self.nan_fault.active():   # injected (bike faults run --fault nan:balance_node)
            m.steer_rate = math.nan
        m.enable = cmd.enable
        m.state_stamp.sec, m.state_stamp.nanosec = divmod(cmd.state_stamp_ns, 1_000_000_000)
        self.pub_cmd.publish(m)
        self._last_cmd = cmd
        self._answered_ns = max(self._answered_ns, cmd.state_stamp_ns)
        compute = time.perf_counter() - t0
        if cmd.state_stamp_ns > 0:
            self.age_publish.add((now_ns - cmd.state_stamp_ns) * 1e-6, cmd.state_stamp_ns)
        self.commands += 1
        self.commands_disabled += not cmd.enable
        # ---- after the command is out: status and state changes
        s = self._status
        s.header.stamp.sec, s.header.stamp.nanosec = m.header.stamp.sec, m.header.stamp.nanosec
        s.state = cmd.state
        s.lean_setpoint = cmd.lean_setpoint
        s.lean_measured = cmd.lean_measured
        s.error = cmd.error
        s.p_term, s.i_term, s.d_term = cmd.p, cmd.i, cmd.d
        s.steer_rate_unlimited = cmd.u_unsat
        s.steer_rate = cmd.steer_rate
        s.rate_saturated = cmd.rate_saturated
        s.angle_protection = cmd.angle_limited
        s.windup_hold = cmd.windup_active
        s.loop_period = cmd.loop_period
        s.compute_time = compute
        lp = self.loop
        s.rejected_nan = lp.rejected_nan
        s.rejected_stale = lp.rejected_stale
        s.stale_tracking = lp.stale_tracking
        self.pub_status.publish(s)
        if cmd.state != self._diag_mode:
            self._on_mode_change(cmd.state)

    def _on_mode_change(self, mode: int) -> None:
        log = self.get_logger()
        if mode == STATE_ERROR:
            log.error(f"no valid {topics.STATE} for {self.loop.cfg.state_timeout_s * 1e3:.0f} "
                      f"ms and no {topics.IMU} for the fallback: commanding zero steer rate "
                      "(enable false)")
        elif mode == STATE_FALLBACK:
            log.error(f"no valid {topics.STATE} for {self.loop.cfg.state_timeout_s * 1e3:.0f} "
                      f"ms: FALLBACK, balancing on the lean from {topics.IMU}, lean setpoint "
                      "ramps to 0")
        elif mode == STATE_NO_TRACKING:
            log.warn(f"no fresh {topics.TRACKING_CMD}: lean setpoint ramps to zero")
        elif self._diag_mode is not None:
            log.info("controlling (state and tracking fresh)")
        self._diag_mode = mode
        self.publish_diagnostics()

    def publish_diagnostics(self) -> None:
        lp = self.loop
        if not lp.started:
            level, text = WARN, f"waiting for the first valid {topics.STATE}"
        elif lp.mode == STATE_ERROR:
            level, text = ERROR, f"{topics.STATE} and {topics.IMU} stale: zero steer rate"
        elif lp.mode == STATE_FALLBACK:
            level, text = ERROR, f"{topics.STATE} stale or invalid: FALLBACK on {topics.IMU}"
        elif lp.mode == STATE_NO_TRACKING:
            level, text = WARN, f"{topics.TRACKING_CMD} stale: lean setpoint ramps to zero"
        else:
            level, text = OK, "controlling"
        self.pub_diag.publish(diagnostic_array(self, level, text, {
            "state": _STATE_NAMES[lp.mode], "trigger": lp.cfg.trigger,
            "commands": self.commands, "commands_disabled": self.commands_disabled,
            "states_used": lp.states_used,
            "rejected_nan": lp.rejected_nan, "rejected_stale": lp.rejected_stale,
            "rejected_invalid": lp.rejected_invalid, "rejected_order": lp.rejected_order,
            "stale_tracking": lp.stale_tracking, "rejected_tracking": lp.rejected_tracking,
            "errors_entered": lp.errors_entered, "fallbacks_entered": lp.fallbacks_entered,
            "clock_steps": lp.clock_steps,
            "fallback_cycles": lp.fallback_cycles, "rejected_imu": lp.rejected_imu,
            "lean_limit_rad": f"{lp.lean_limit:.4f}",
            "lean_setpoint_rad": f"{lp.setpoint:.5f}", "speed_cmd_m_s": f"{self.speed_cmd:.3f}",
        }))

    # ------------------------------------------------------------------ parameters
    def _on_set_parameters(self, params) -> SetParametersResult:
        mine = [q for q in params if q.name in PARAM_NAMES]
        if not mine:
            return SetParametersResult(successful=True)
        fixed = sorted(q.name for q in mine if q.name in RESTART_ONLY)
        if fixed:
            return SetParametersResult(successful=False,
                                       reason=f"{', '.join(fixed)}: set at start only")
        p = dict(self.p)
        moving = self.loop.speed > MOVING_SPEED
        for q in mine:
            v = q.value
            if isinstance(self.p[q.name], float) and isinstance(v, int) \
                    and not isinstance(v, bool):
                v = float(v)
            why = refusal(BALANCE_GUARDS, q.name, v, self._start_p, moving)
            if why:
                self.params_refused += 1
                self.get_logger().warn(why)
                return SetParametersResult(successful=False, reason=why)
            p[q.name] = v
        try:
            pid, cfg = build(p)
        except BalanceInputError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        gains_changed = any(p[k] != self.p[k] for k in p
                            if k not in ("state_timeout_s", "tracking_timeout_s",
                                         "setpoint_ramp_rate", "max_lean_setpoint",
                                         "steer_protection", "fallback", "imu_timeout_s"))
        self.loop.configure(pid if gains_changed else None, cfg)
        self.p = p
        self.get_logger().info("parameters set: " + ", ".join(
            f"{q.name}={q.value}" for q in mine))
        return SetParametersResult(successful=True)


    def on_shutdown(self) -> None:
        lp = self.loop
        summary = {"nan_fault": self.nan_fault.summary(),
                   "lockstep_held_answers": self.held_answers,
                   "lockstep_pending": self._pending is not None,
                   "commands": self.commands, "commands_disabled": self.commands_disabled,
                   "rejected_nan": lp.rejected_nan, "rejected_stale": lp.rejected_stale,
                   "stale_tracking": lp.stale_tracking,
                   "params_refused": self.params_refused,
                   "gate_foreign": self.gate.foreign, "gate_unarmed": self.gate.unarmed,
                   "fallbacks_entered": lp.fallbacks_entered,
                   "fallback_cycles": lp.fallback_cycles,
                   "release_age_s": lp.cfg.release_age_s,
                   "released_held": self.released_held, "released_late": self.released_late,
                   "state_age_at_entry": self.age_entry.summary(),
                   "state_age_at_publish": self.age_publish.summary()}
        print("balance_node summary " + json.dumps(summary), flush=True)
        write_trace(NODE_NAME, {"state_age_at_entry": self.age_entry,
                                "state_age_at_publish": self.age_publish})


def main(args=None):
    sys.exit(run_node(BalanceNode, args))


if __name__ == "__main__":
    main()
