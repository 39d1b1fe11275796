"""``can_bridge_node``: the bike's CAN bus on the ROS graph (lifecycle node, thin wrapper of
:class:`bike_can_bridge.bridge_core.BridgeCore`).

Lifecycle: configure opens the python-can bus (``interface``, ``channel``, ``bitrate``);
activate starts the Notifier and the 5 ms safety thread (streaming); deactivate sends the
disable frames (steer 0 DISABLED, drive STOP) and stops streaming; cleanup / shutdown close the
bus. With ``autostart`` the node configures and activates itself once spinning (``bike run
--plant can``).

Publishes /bike/imu, /bike/joint_states, /bike/gnss exactly as the sim plant does (the same
``bike_common.msgconv`` builders; stamps are the frames' receive times), /bike/plant/status at
10 Hz and /diagnostics at 1 Hz and on every safety event; subscribes /bike/cmd/steer_rate and
the speed of /bike/tracking_cmd and /bike/supervisor/status (the command gate of the drive,
:class:`BridgeCore`; docs/safety.md). Service ``~/reset_estop`` (std_srvs/Trigger) clears a
latched e-stop; it exists only with ``operator_estop_reset: true`` (an explicit operator
choice, never a call any node can make by default).

With ``lockstep`` (``bike run --plant can --lockstep``, in front of a lockstep virtual ECU)
the bridge steps the ECU by its answers as the sim plant node steps itself
(:mod:`bike_can_bridge.lockstep_link`): it publishes /clock from the ECU's ``SIM_TICK``
frames, stamps each tick's samples with the tick's stamp, waits for the tick's answers
(/bike/cmd/steer_rate, /bike/state, /bike/mpc/status, /bike/tracking_cmd,
/bike/supervisor/status) and then lets the ECU integrate the next tick (``SIM_STEP``); its
watchdogs, drive command and heartbeat run once per tick on plant time, its PlantStatus on
every 10th tick. It starts once every sample has a reader and every answer a publisher
(``lockstep_autostart``) or on ``~/lockstep_start`` (std_srvs/Trigger); an answer later than
``lockstep_timeout_s`` (wall) ends the node with exit code 3 and one line naming the silent
node.
"""

from __future__ import annotations

import json
import math
import sys
import time

import can
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, NavSatFix
from std_srvs.srv import Trigger

from bike_can_bridge.bridge_core import ERROR, BridgeConfig, BridgeCore, Sinks
from bike_can_bridge.canlog import FrameLog, open_writer
from bike_can_bridge.protocol import Codec, close_bus, delay_summary, load_dbc, open_bus
from bike_common import lockstep as lockstep_grid
from bike_common import msgconv, topics
from bike_common.node import (
    CONTROL_QOS,
    DEFAULT_PUB_QOS,
    DEFAULT_QOS,
    SENSOR_QOS,
    ParamSpec,
    declare_parameters,
    diagnostic_array,
    run_node,
    stamp_to_ns,
)
from bike_msgs.msg import (
    BikeState,
    MpcStatus,
    PlantStatus,
    SteerRateCommand,
    SupervisorStatus,
    TrackingCommand,
)

PARAMS = (
    ParamSpec("autostart", False, "configure and activate at start (bike run --plant can)"),
    ParamSpec("interface", "socketcan", "python-can interface: socketcan (bike), remote "
              "(python-can-remote, ws://127.0.0.1:PORT/), virtual (tests)"),
    ParamSpec("channel", "can0", "python-can channel: can0, ws://127.0.0.1:PORT/, a name"),
    ParamSpec("bitrate", 500000, "CAN bitrate [bit/s] (socketcan: set with ip link)",
              10000, 1000000),
    ParamSpec("dbc_file", "", "DBC file (empty: share/bike_can_bridge/bike.dbc)"),
    ParamSpec("steer_timeout_s", 0.05, "no steer command this long -> safe stop [s]",
              0.01, 1.0),
    ParamSpec("driver_timeout_s", 0.1, "no motor-driver heartbeat this long -> safe stop [s]",
              0.02, 2.0),
    ParamSpec("require_driver", True, "forward commands only while the driver heartbeat "
              "is alive"),
    ParamSpec("steer_rate_max", 10.0, "steer-rate envelope: commands beyond are clamped and "
              "counted [rad/s]", 0.1, 20.0),
    ParamSpec("speed_min", 0.0, "speed envelope, lower [m/s]", 0.0, 15.0),
    ParamSpec("speed_max", 8.0, "speed envelope, upper [m/s]", 0.0, 15.0),
    ParamSpec("wheel_radius", topics.WHEEL_RADIUS_M, "rear wheel radius [m] (odometer)",
              0.1, 1.0),
    ParamSpec("gyro_noise_std", 0.002, "gyro noise std for the Imu covariance [rad/s]",
              0.0, 1.0),
    ParamSpec("accel_noise_std", 0.02, "accelerometer noise std for the Imu covariance "
              "[m/s^2]", 0.0, 10.0),
    ParamSpec("log_file", "", "record every received and sent frame (.log candump, .asc, "
              ".blf)"),
    ParamSpec("speed_timeout_s", 0.3, "no speed command this long (after the first): the "
              "drive ramps down [s]", 0.02, 10.0),
    ParamSpec("supervisor_timeout_s", 0.2, "supervisor status missing this long (once seen, "
              "or with require_supervisor): the drive ramps down [s]", 0.02, 5.0),
    ParamSpec("require_supervisor", False, "ramp the drive down while no supervisor status "
              "arrives (else only once one has been seen)"),
    ParamSpec("stop_decel", 1.0, "deceleration of the own STOPPING [m/s^2]", 0.05, 10.0),
    ParamSpec("operator_estop_reset", False, "offer ~/reset_estop (the operator's e-stop "
              "release); false: a latched e-stop needs a restart of the bridge"),
    ParamSpec("lockstep", False, "step a lockstep virtual ECU by the graph's answers and "
              "publish /clock (bike run --plant can --lockstep; never on the bike)"),
    ParamSpec("lockstep_supervisor", False, "lockstep: a supervisor is in the graph (its "
              "statuses answer from tick 0; else from its first status)"),
    ParamSpec("lockstep_autostart", True, "lockstep: start once every sample has a reader and "
              "every answer a publisher (false: on ~/lockstep_start)"),
    ParamSpec("lockstep_timeout_s", 10.0, "lockstep: wall time an answer may take before the "
              "bridge names the silent node and exits with code 3 [s]", 0.1, 600.0),
)


class CanBridgeNode(LifecycleNode):
    def __init__(self):
        super().__init__("can_bridge_node")
        self.p = declare_parameters(self, PARAMS, read_only=True)
        p = self.p
        self.cfg = BridgeConfig(steer_timeout_s=p["steer_timeout_s"],
                                driver_timeout_s=p["driver_timeout_s"],
                                require_driver=p["require_driver"],
                                steer_rate_max=p["steer_rate_max"], speed_min=p["speed_min"],
                                speed_max=p["speed_max"], wheel_radius_m=p["wheel_radius"],
                                speed_timeout_s=p["speed_timeout_s"],
                                supervisor_timeout_s=p["supervisor_timeout_s"],
                                require_supervisor=p["require_supervisor"],
                                stop_decel=p["stop_decel"])
        self.codec = Codec(load_dbc(p["dbc_file"] or None))
        # validates the envelope against the DBC now (a refused parameter exits with 2)
        BridgeCore(self.codec, self.cfg)
        self.gyro_var = p["gyro_noise_std"] ** 2
        self.accel_var = p["accel_noise_std"] ** 2
        self.bus: can.BusABC | None = None
        self.core: BridgeCore | None = None
        self.log_writer = None
        self.last_latency = 0.0
        self.latencies: list[float] = []    # steer command arrival - state stamp [s]
        self.sample_ages: list[float] = []  # IMU publish time - sample stamp [s]
        self.pub_imu = self.create_lifecycle_publisher(Imu, topics.IMU, SENSOR_QOS)
        self.pub_joints = self.create_lifecycle_publisher(JointState, topics.JOINT_STATES,
                                                          SENSOR_QOS)
        self.pub_gnss = self.create_lifecycle_publisher(NavSatFix, topics.GNSS, SENSOR_QOS)
        self.pub_status = self.create_lifecycle_publisher(PlantStatus, topics.PLANT_STATUS,
                                                          DEFAULT_PUB_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, DEFAULT_PUB_QOS)
        self.create_subscription(SteerRateCommand, topics.STEER_RATE_CMD, self.on_steer,
                                 CONTROL_QOS)
        self.create_subscription(TrackingCommand, topics.TRACKING_CMD, self.on_tracking,
                                 CONTROL_QOS)
        self.create_subscription(SupervisorStatus, topics.SUPERVISOR_STATUS, self.on_supervisor,
                                 DEFAULT_QOS)
        if p["operator_estop_reset"]:
            self.create_service(Trigger, "~/reset_estop", self.on_reset_estop)
        self.link = None
        self._ls_started = False
        self._ls_start_timer = None
        self._exit_code = 0
        if p["lockstep"]:
            from bike_can_bridge.lockstep_link import LockstepLink

            self.link = LockstepLink(p["lockstep_timeout_s"], p["lockstep_supervisor"])
            self.pub_clock = self.create_publisher(Clock, topics.CLOCK, DEFAULT_PUB_QOS)
            self.create_subscription(BikeState, topics.STATE, self.on_state, CONTROL_QOS)
            self.create_subscription(MpcStatus, topics.MPC_STATUS, self.on_mpc_status,
                                     DEFAULT_QOS)
            self.create_service(Trigger, "~/lockstep_start", self.on_lockstep_start)
            self.create_timer(0.05, self.on_lockstep_watchdog)   # wall clock
        self.create_timer(0.1, self.on_status)
        self.create_timer(1.0, self.on_diag)
        self._autostart_timer = None
        if p["autostart"]:
            self._autostart_timer = self.create_timer(0.0, self._autostart)

    # ------------------------------------------------------------------ lifecycle
    def _autostart(self) -> None:
        self._autostart_timer.cancel()
        self.destroy_timer(self._autostart_timer)
        if self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
            self.trigger_activate()

    def on_configure(self, state) -> TransitionCallbackReturn:
        p = self.p
        try:
            self.bus = open_bus(p["interface"], p["channel"], p["bitrate"])
        except Exception as exc:  # noqa: BLE001 - any backend error fails the transition
            self.get_logger().error(f"cannot open CAN bus {p['interface']} {p['channel']}: "
                                    f"{exc}")
            self._diag(ERROR, f"cannot open CAN bus: {exc}")
            return TransitionCallbackReturn.FAILURE
        if self.link is not None:
            link = self.link
            sinks = Sinks(imu=lambda s: link.add("imu", s),
                          joints=lambda s: link.add("joints", s),
                          gnss=lambda s: link.add("gnss", s), event=self.on_event,
                          tick=self._on_sim_tick)
            self.core = BridgeCore(self.codec, self.cfg, sinks, clock=link.plant_time,
                                   lockstep=True)
        else:
            self.core = BridgeCore(self.codec, self.cfg, Sinks(
                imu=self.publish_imu, joints=self.publish_joints, gnss=self.publish_gnss,
                event=self.on_event))
        self.get_logger().info(f"configured: {p['interface']} {p['channel']} "
                               f"{p['bitrate']} bit/s")
        return super().on_configure(state)

    def on_activate(self, state) -> TransitionCallbackReturn:
        ret = super().on_activate(state)  # enables the lifecycle publishers
        self.t_streaming = time.monotonic()
        listeners = ()
        if self.p["log_file"]:
            self.log_writer = FrameLog(open_writer(self.p["log_file"]))
            listeners = (self.log_writer,)
        self.core.start_streaming(self.bus, listeners=listeners,
                                  thread=self.link is None)
        self.get_logger().info("active: streaming")
        if self.link is not None and self.p["lockstep_autostart"] and not self._ls_started:
            self._ls_start_timer = self.create_timer(0.1, self._lockstep_start)
        return ret

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self._stop_streaming()
        self.get_logger().info("inactive: disable frames sent")
        return super().on_deactivate(state)

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        self._close()
        return super().on_cleanup(state)

    def on_shutdown(self, state=None):
        """Lifecycle shutdown transition, and run_node's hook at process exit (no state)."""
        self._stop_streaming()
        self._close()
        if state is not None:
            return super().on_shutdown(state)
        return None

    def _stop_streaming(self) -> None:
        if self.core is not None and self.core.active:
            self.core.stop_streaming(send_disable=True)
            summary = self.core.status()
            summary["actuation_latency"] = delay_summary(self.latencies)
            summary["imu_sample_age_at_publish"] = delay_summary(self.sample_ages)
            summary["imu_frame_age_at_rx"] = delay_summary(self.core.rx_ages)
            if self.link is not None:
                summary["lockstep"] = self.link.summary()
            print("can_bridge_node summary " + json.dumps(summary), flush=True)
        if self.log_writer is not None:
            self.log_writer.stop()
            self.log_writer = None

    def _close(self) -> None:
        if self.bus is not None:
            try:
                err = close_bus(self.bus)
            except Exception as exc:  # noqa: BLE001 - an interface's own failure: report it
                err = repr(exc)
            if err is not None:
                self.get_logger().warn(f"bus shutdown: {err}")
            self.bus = None
        self.core = None

    # ------------------------------------------------------------------ sinks (rx thread)
    @staticmethod
    def _stamp(t: float, ns: int | None = None):
        return Time(nanoseconds=int(round(t * 1e9)) if ns is None else ns).to_msg()

    def publish_imu(self, s, ns: int | None = None) -> None:
        self.pub_imu.publish(msgconv.imu_msg(self._stamp(s.stamp, ns), s.gyro, s.accel,
                                             self.gyro_var, self.accel_var))
        if ns is None:
            self.sample_ages.append(time.time() - s.stamp)

    def publish_joints(self, s, ns: int | None = None) -> None:
        self.pub_joints.publish(msgconv.joint_msg(self._stamp(s.stamp, ns), s.steer,
                                                  s.steer_rate, s.wheel_angle, s.wheel_rate))

    def publish_gnss(self, s, ns: int | None = None) -> None:
        import numpy as np

        m = msgconv.gnss_msg(self._stamp(s.stamp, ns), s.lat, s.lon, s.alt,
                             np.array(s.cov_enu()))
        if s.fix == "NO_FIX":
            m.status.status = m.status.STATUS_NO_FIX
        elif s.fix == "SBAS_FIX":
            m.status.status = m.status.STATUS_SBAS_FIX
        elif s.fix == "GBAS_FIX":
            m.status.status = m.status.STATUS_GBAS_FIX
        self.pub_gnss.publish(m)

    def on_event(self, level: int, text: str) -> None:
        """A safety event from the core (any thread). Not once the context is shutting down:
        the safety thread runs until on_shutdown stops it, and rcl calls on an invalid
        context from it can crash the process (a SIGSEGV at exit was seen when the
        supervisor's status stopped during the graph's shutdown)."""
        if not self.context.ok():
            print(f"can_bridge_node event during shutdown: {text}", flush=True)
            return
        # one logging call per severity: rclpy binds a call site to the severity of its first
        # call and raises ValueError for any other (one shared call site made every SAFE_STOP
        # after a "safe stop cleared" raise here: not logged, and no ERROR on /diagnostics)
        if level == ERROR:
            self.get_logger().error(text)
        else:
            self.get_logger().info(text)
        self._diag(level, text)

    # ------------------------------------------------------------------ lockstep
    def _lockstep_missing(self) -> list[str]:
        writers = lockstep_grid.ANSWERS + ((topics.SUPERVISOR_STATUS,)
                                      if self.p["lockstep_supervisor"] else ())
        return lockstep_grid.missing_peers(lockstep_grid.SAMPLES, writers, self.count_subscribers,
                                           self.count_publishers)

    def on_lockstep_start(self, request, response):
        started = self._ls_started
        active = self.core is not None and self.core.active
        response.success, response.message = lockstep_grid.start_reply(
            started, self._lockstep_missing(),
            "" if active else "waiting for the bridge to stream (lifecycle: active)")
        if response.success and not started:
            self._lockstep_start()
        return response

    def _lockstep_start(self) -> None:
        """Tick 0 (``SIM_STEP 0``) once the bridge streams and the graph is up."""
        if self._ls_started or self.core is None or not self.core.active \
                or self._lockstep_missing():
            return
        self._ls_started = True
        if self._ls_start_timer is not None:
            self._ls_start_timer.cancel()
        self.get_logger().info("lockstep: the graph is up; tick 0")
        with self.core.lock:
            self.core.send_sim_step(0)

    def _on_sim_tick(self, tick: int) -> None:
        """``SIM_TICK`` (receive thread, the core's lock held): publish the tick, wait for
        its answers (or step on at once when it has no IMU sample)."""
        core, link = self.core, self.link
        got = link.on_tick(tick, released=core.last_enabled_steer_t is not None,
                           wall=time.monotonic())
        if got is None:
            self.get_logger().warn(f"lockstep: SIM_TICK {tick} out of order (tick "
                                   f"{link.tick} published): ignored",
                                   throttle_duration_sec=1.0)
            return
        samples, waits = got
        # as the sim plant node: /clock, its status, then the samples
        self._publish_tick(samples, status=link.status_due())
        if core.tilt:
            link.end()
        if not waits:
            self._lockstep_step()

    def _publish_tick(self, samples, status: bool = False) -> None:
        ns = self.link.stamp_ns()
        clk = Clock()
        clk.clock = Time(nanoseconds=ns).to_msg()
        self.pub_clock.publish(clk)
        if status:
            self.on_status(lockstep=True)
        publish = {"imu": self.publish_imu, "joints": self.publish_joints,
                   "gnss": self.publish_gnss}
        for kind, s in samples:
            publish[kind](s, ns)

    def _lockstep_step(self) -> None:
        """The tick is answered (the core's lock held): the safety step at its plant time
        (watchdogs, drive command, heartbeat), then ``SIM_STEP`` of the next tick."""
        self.core.tick(self.link.plant_time())
        ended_before = self.link.ended
        nxt = self.link.next_tick()
        if nxt is None:
            if not ended_before:
                self.get_logger().info(f"lockstep: the ride has ended; the ECU stops at "
                                       f"t = {self.link.plant_time():.2f} s")
            return
        self.core.send_sim_step(nxt)

    def _answered(self, done: bool) -> None:
        if done:
            self._lockstep_step()

    def on_state(self, msg: BikeState) -> None:
        if self.core is not None:
            with self.core.lock:
                self._answered(self.link.waits.on_state(stamp_to_ns(msg.header.stamp)))

    def on_mpc_status(self, msg: MpcStatus) -> None:
        if self.core is None:
            return
        with self.core.lock:
            if msg.status == MpcStatus.STATUS_GOAL:
                self.link.end()
            self._answered(self.link.waits.on_mpc_status(
                stamp_to_ns(msg.header.stamp), lockstep_grid.mpc_commands(msg.status)))

    def on_lockstep_watchdog(self) -> None:
        if self.core is None:
            return
        now = time.monotonic()
        with self.core.lock:
            if self.link.resend_due(now):
                self.get_logger().warn(f"lockstep: tick {self.link.plant_time():.2f} s not "
                                       "answered after 1 s: its samples sent again",
                                       throttle_duration_sec=5.0)
                self._publish_tick(self.link.current)
            why = self.link.overdue(now)
        if why and not self._exit_code:
            self._exit_code = 3
            self.get_logger().fatal(f"lockstep: {why} at plant time "
                                    f"{self.link.plant_time():.2f} s; ending the ride")
            raise SystemExit(3)

    # ------------------------------------------------------------------ ROS callbacks
    def on_steer(self, msg: SteerRateCommand) -> None:
        if self.core is None:
            return
        if self.link is not None:
            with self.core.lock:
                # sent at once: the ECU holds it over the tick it answers; a refused (NaN)
                # one still answers its tick (the node did answer)
                self.core.command_steer(msg.steer_rate, msg.enable)
                self._answered(self.link.waits.on_command(stamp_to_ns(msg.state_stamp)))
            return
        self.core.command_steer(msg.steer_rate, msg.enable)
        if stamp_to_ns(msg.state_stamp) > 0:
            now = self.get_clock().now().nanoseconds
            self.last_latency = (now - stamp_to_ns(msg.state_stamp)) * 1e-9
            self.latencies.append(self.last_latency)

    def on_tracking(self, msg: TrackingCommand) -> None:
        if self.core is None:
            return
        self.core.command_speed(msg.speed)
        if self.link is not None:
            with self.core.lock:
                self._answered(self.link.waits.on_tracking(stamp_to_ns(msg.state_stamp)))

    def on_supervisor(self, msg: SupervisorStatus) -> None:
        if self.core is None:
            return
        if not self.core.on_supervisor(msg.mode, msg.speed_limit, msg.lean_setpoint_limit,
                                       session=msg.session, arm_seq=msg.arm_seq):
            self.get_logger().warn("supervisor status with a bad mode or limit, or of another "
                                   "supervisor session, rejected", throttle_duration_sec=1.0)
        if self.link is not None:
            with self.core.lock:
                self.link.supervisor_seen()
                self._answered(self.link.waits.on_supervisor(stamp_to_ns(msg.header.stamp)))

    def on_reset_estop(self, request, response):
        if self.core is None:
            response.success, response.message = False, "not configured"
            return response
        response.success, response.message = self.core.reset_estop()
        return response

    def on_status(self, lockstep: bool = False) -> None:
        """PlantStatus: 10 Hz on the wall clock; in lockstep on every 10th tick only."""
        if self.core is None or not self.core.active or (self.link is not None
                                                         and not lockstep):
            return
        c = self.core.counters
        m = PlantStatus()
        m.fallen = bool(self.core.tilt)
        if lockstep:
            m.header.stamp = Time(nanoseconds=self.link.stamp_ns()).to_msg()
            m.sim_time = float(self.link.plant_time())
        else:
            m.header.stamp = self.get_clock().now().to_msg()
            # bridge time since streaming started
            m.sim_time = float(self.core.clock() - self.t_streaming)
        # "held" while the driver says its launch rig holds the bike (DRIVER_STATUS HELD: the
        # rig lets go at the first enabled steer command, after at least its minimum hold;
        # in lockstep that minimum is what counts, balance commands from the second tick);
        # before any driver status, until the first enabled steer command went out
        state = self.core.driver_values.get("DriverState")
        m.held = (str(state) == "HELD" if state is not None
                  else self.core.last_enabled_steer_t is None)
        m.distance = float(self.core.distance)
        m.actuation_latency = float(self.last_latency)
        m.commands_received = int(c["commands_steer"])
        m.commands_rejected = int(c["commands_rejected"] + c["clamped_steer"]
                                  + c["clamped_speed"])
        m.commands_refused = int(c["commands_rejected"])
        # the real bike measures no tyre forces; a tilt is a fall of unknown cause
        m.friction_use_rear = m.friction_use_front = math.nan
        m.fall_reason = "lean" if m.fallen else ""
        self.pub_status.publish(m)

    def _diag(self, level: int, message: str, values: dict | None = None) -> None:
        self.pub_diag.publish(diagnostic_array(self, level, message, values or {}))

    def on_diag(self) -> None:
        if self.core is None:
            self._diag(1, "unconfigured" if self.bus is None else "inactive")
            return
        st = self.core.status()
        self._diag(st.pop("level"), st.pop("message"), st)


def main(args=None):
    sys.exit(run_node(CanBridgeNode, args))


if __name__ == "__main__":
    main()
