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
"""

from __future__ import annotations

import json
import sys
import time

import can
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.time import Time
from sensor_msgs.msg import Imu, JointState, NavSatFix
from std_srvs.srv import Trigger

from bike_can_bridge.bridge_core import ERROR, BridgeConfig, BridgeCore, Sinks
from bike_can_bridge.canlog import FrameLog, open_writer
from bike_can_bridge.protocol import Codec, close_bus, delay_summary, load_dbc, open_bus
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
from bike_msgs.msg import PlantStatus, SteerRateCommand, SupervisorStatus, TrackingCommand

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
        self.core.start_streaming(self.bus, listeners=listeners)
        self.get_logger().info("active: streaming")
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
    def _stamp(t: float):
        return Time(nanoseconds=int(round(t * 1e9))).to_msg()

    def publish_imu(self, s) -> None:
        self.pub_imu.publish(msgconv.imu_msg(self._stamp(s.stamp), s.gyro, s.accel,
                                             self.gyro_var, self.accel_var))
        self.sample_ages.append(time.time() - s.stamp)

    def publish_joints(self, s) -> None:
        self.pub_joints.publish(msgconv.joint_msg(self._stamp(s.stamp), s.steer, s.steer_rate,
                                                  s.wheel_angle, s.wheel_rate))

    def publish_gnss(self, s) -> None:
        import numpy as np

        m = msgconv.gnss_msg(self._stamp(s.stamp), s.lat, s.lon, s.alt,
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

    # ------------------------------------------------------------------ ROS callbacks
    def on_steer(self, msg: SteerRateCommand) -> None:
        if self.core is None:
            return
        self.core.command_steer(msg.steer_rate, msg.enable)
        if stamp_to_ns(msg.state_stamp) > 0:
            now = self.get_clock().now().nanoseconds
            self.last_latency = (now - stamp_to_ns(msg.state_stamp)) * 1e-9
            self.latencies.append(self.last_latency)

    def on_tracking(self, msg: TrackingCommand) -> None:
        if self.core is not None:
            self.core.command_speed(msg.speed)

    def on_supervisor(self, msg: SupervisorStatus) -> None:
        if self.core is not None and not self.core.on_supervisor(
                msg.mode, msg.speed_limit, msg.lean_setpoint_limit, session=msg.session,
                arm_seq=msg.arm_seq):
            self.get_logger().warn("supervisor status with a bad mode or limit, or of another "
                                   "supervisor session, rejected", throttle_duration_sec=1.0)

    def on_reset_estop(self, request, response):
        if self.core is None:
            response.success, response.message = False, "not configured"
            return response
        response.success, response.message = self.core.reset_estop()
        return response

    def on_status(self) -> None:
        if self.core is None or not self.core.active:
            return
        c = self.core.counters
        m = PlantStatus()
        m.header.stamp = self.get_clock().now().to_msg()
        m.fallen = bool(self.core.tilt)
        # bridge time since streaming started; "held" until the first enabled steer command
        # went out (the ECU's launcher releases the bike on it)
        m.sim_time = float(self.core.clock() - self.t_streaming)
        m.held = self.core.last_enabled_steer_t is None
        m.distance = float(self.core.distance)
        m.actuation_latency = float(self.last_latency)
        m.commands_received = int(c["commands_steer"])
        m.commands_rejected = int(c["commands_rejected"] + c["clamped_steer"]
                                  + c["clamped_speed"])
        m.commands_refused = int(c["commands_rejected"])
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
