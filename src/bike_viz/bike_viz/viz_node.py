"""``viz_node``: the bike as ROS tools (RViz, Foxglove, any rosbag2 reader) see it. Wiring only:
the frames and covariances are :mod:`bike_common.frames`, the description
:mod:`bike_model.urdf`, the messages :mod:`bike_viz.messages` and :mod:`bike_viz.markers`.

Publishes

* ``/tf`` (per ``/bike/state``): ``odom -> base_link`` from the estimate (lean in the rotation)
  and the movable joints of the URDF from the newest ``/bike/joint_states``;
* ``/tf_static`` (latched): ``map -> odom`` (identity, REP 105) and the fixed joints;
* ``/bike/odom`` (nav_msgs/Odometry, estimate with covariance) and ``/sim/ground_truth/odom``
  (truth, when the sim plant publishes it);
* ``/robot_description`` (std_msgs/String, latched): the URDF from Table I;
* ``/bike/markers`` (visualization_msgs/MarkerArray, ``marker_rate_hz``): reference ahead,
  MPC prediction, lean setpoint and limits (the supervisor's lean-setpoint limit where it is
  tighter than ``lean_limit_rad``), the supervisor's mode from ``/bike/supervisor/status``
  (``supervisor: no status`` when none arrived for ``supervisor_timeout_s``, measured on the
  node's monotonic clock at arrival) and the friction use ``v psi_dot / (mu g)`` of the truth
  (the estimate when no truth arrives; bike_viz.markers says why this approximation);
* ``/diagnostics`` at 1 Hz.

It runs outside the control chain: the estimator publishes nothing more, and every input that
a chain node writes reliably (``/bike/state``, ``/sim/ground_truth``, ``/bike/tracking_cmd``,
``/bike/supervisor/status``) is read best effort, so a late viz_node never makes a chain writer
wait for acknowledgements (bike_common.node.PUBLISH_DEPTH). A non-finite state or joint value,
an unknown joint name and a supervisor status with a non-finite or negative limit are counted
and skipped.
"""

from __future__ import annotations

import json
import math
import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from bike_common import topics
from bike_common.node import (
    DEFAULT_PUB_QOS,
    DEFAULT_QOS,
    LATCHED_QOS,
    OK,
    SENSOR_QOS,
    WARN,
    ParameterError,
    ParamSpec,
    declare_parameters,
    diagnostic_array,
    run_node,
)
from bike_model.params import BikeParams, ParamsError, load_params
from bike_model.urdf import bike_joints, bike_urdf, default_imu_xyz
from bike_msgs.msg import BikeState, PlantStatus, SupervisorStatus, TrackingCommand
from bike_viz import markers, messages

PARAMS = (
    ParamSpec("params_file", "", "bike parameter YAML (empty: Table I)", read_only=True),
    ParamSpec("wheel_radius", topics.WHEEL_RADIUS_M, "wheel radius of the description [m]",
              0.05, 2.0, read_only=True),
    ParamSpec("imu_xyz", list(default_imu_xyz()), "imu_link in base_link [m] (default: the "
              "nominal bike's mount, where the plant and the estimator have it)",
              read_only=True),
    ParamSpec("gnss_xyz", [0.0, 0.0, 0.0], "gnss_link (antenna) in base_link [m]",
              read_only=True),
    ParamSpec("path_ahead_m", 20.0, "length of the reference shown ahead of the bike [m]",
              1.0, 1000.0),
    ParamSpec("lean_limit_rad", math.pi / 6, "lean bound drawn (the MPC's, Table III) [rad]",
              0.0, 1.5),
    ParamSpec("supervisor_timeout_s", markers.SUPERVISOR_TIMEOUT_S, "without a supervisor "
              "status for this long the markers say so [s]", 0.05, 10.0),
    ParamSpec("mu", markers.MU_DEFAULT, "tyre-road friction of the friction-use marker",
              0.05, 2.0),
    ParamSpec("marker_rate_hz", 10.0, "rate of /bike/markers [Hz]", 0.5, 50.0, read_only=True),
)

#: tf2's QoS: /tf reliable volatile depth 100; /tf_static reliable transient local depth 1.
TF_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
#: inputs a chain node writes reliably, read best effort (module docstring)
CHAIN_READ_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                            reliability=ReliabilityPolicy.BEST_EFFORT,
                            durability=DurabilityPolicy.VOLATILE)


def _state_vector(m: BikeState) -> list[float]:
    return [m.x, m.y, m.psi, m.v, m.phi, m.phi_dot, m.delta, m.delta_dot]


class VizNode(Node):
    def __init__(self):
        super().__init__("viz_node")
        p = declare_parameters(self, PARAMS)
        try:
            params = load_params(p["params_file"]) if p["params_file"] else None
            self.joints = bike_joints(params, p["wheel_radius"], p["imu_xyz"], p["gnss_xyz"])
            urdf = bike_urdf(params, p["wheel_radius"], p["imu_xyz"], p["gnss_xyz"])
        except (ParamsError, ValueError) as exc:
            raise ParameterError(str(exc)) from exc
        bp = params or BikeParams()
        self.p_sin, self.wheelbase = bp.p, bp.b
        self.g, self.a_cog = bp.g, bp.a
        self.movable = {j.name for j in self.joints if j.type != "fixed"}
        self.counts = {"state": 0, "state_invalid": 0, "state_rejected": 0, "truth": 0,
                       "truth_rejected": 0, "joints": 0, "joints_rejected": 0, "tf": 0,
                       "supervisor": 0, "supervisor_rejected": 0, "markers": 0}
        self.joint_pos: dict[str, float] = {}
        self.joint_stamp = None
        self.state: BikeState | None = None
        self.cmd: TrackingCommand | None = None
        self.path_xy = np.zeros((0, 2))
        self.path_closed = False
        self.prediction_xy = np.zeros((0, 2))
        self.supervisor: SupervisorStatus | None = None
        self.supervisor_t: float | None = None   # time.monotonic() at its arrival
        self.truth: BikeState | None = None
        self.truth_t: float | None = None        # time.monotonic() at its arrival
        self.plant: PlantStatus | None = None
        self.plant_t: float | None = None        # time.monotonic() at its arrival

        self.pub_tf = self.create_publisher(TFMessage, topics.TF, TF_QOS)
        self.pub_tf_static = self.create_publisher(TFMessage, topics.TF_STATIC, LATCHED_QOS)
        self.pub_odom = self.create_publisher(Odometry, topics.ODOM, DEFAULT_PUB_QOS)
        self.pub_truth = self.create_publisher(Odometry, topics.GROUND_TRUTH_ODOM,
                                               DEFAULT_PUB_QOS)
        self.pub_desc = self.create_publisher(String, topics.ROBOT_DESCRIPTION, LATCHED_QOS)
        self.pub_markers = self.create_publisher(MarkerArray, topics.MARKERS, DEFAULT_PUB_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                              DEFAULT_PUB_QOS)
        now = self.get_clock().now().to_msg()
        self.pub_desc.publish(String(data=urdf))
        self.pub_tf_static.publish(TFMessage(transforms=messages.static_transforms(
            now, self.joints)))

        self.create_subscription(BikeState, topics.STATE, self.on_state, CHAIN_READ_QOS)
        self.create_subscription(BikeState, topics.GROUND_TRUTH, self.on_truth, CHAIN_READ_QOS)
        self.create_subscription(JointState, topics.JOINT_STATES, self.on_joints, SENSOR_QOS)
        self.create_subscription(TrackingCommand, topics.TRACKING_CMD, self.on_cmd,
                                 CHAIN_READ_QOS)
        self.create_subscription(Path, topics.REFERENCE_PATH, self.on_path, LATCHED_QOS)
        self.create_subscription(Path, topics.MPC_PREDICTION, self.on_prediction, DEFAULT_QOS)
        self.create_subscription(SupervisorStatus, topics.SUPERVISOR_STATUS, self.on_supervisor,
                                 CHAIN_READ_QOS)
        self.create_subscription(PlantStatus, topics.PLANT_STATUS, self.on_plant, DEFAULT_QOS)
        self.create_timer(1.0 / p["marker_rate_hz"], self.on_markers)
        self.create_timer(1.0, self.on_diag)
        self.get_logger().info(f"viz_node up: {len(self.joints)} joints, movable "
                               f"{sorted(self.movable)}")

    # ------------------------------------------------------------------ inputs
    def on_state(self, m: BikeState) -> None:
        s = _state_vector(m)
        if not all(math.isfinite(v) for v in s):
            self.counts["state_rejected"] += 1
            return
        if not m.valid:
            self.counts["state_invalid"] += 1   # estimator not initialised: nothing to show
            return
        self.counts["state"] += 1
        self.state = m
        cov = m.covariance if all(math.isfinite(c) for c in m.covariance) else None
        self.pub_odom.publish(messages.odometry(m.header.stamp, s, cov, self.p_sin,
                                                self.wheelbase))
        tfs = [messages.base_transform(m.header.stamp, s)]
        if self.joint_stamp is not None:
            tfs += messages.joint_transforms(self.joint_stamp, self.joints, self.joint_pos)
        self.pub_tf.publish(TFMessage(transforms=tfs))
        self.counts["tf"] += 1

    def on_truth(self, m: BikeState) -> None:
        s = _state_vector(m)
        if not all(math.isfinite(v) for v in s):
            self.counts["truth_rejected"] += 1
            return
        self.counts["truth"] += 1
        self.truth, self.truth_t = m, time.monotonic()
        self.pub_truth.publish(messages.odometry(m.header.stamp, s, None, self.p_sin,
                                                 self.wheelbase, frame_id=topics.MAP_FRAME))

    def on_joints(self, m: JointState) -> None:
        ok = {}
        for name, pos in zip(m.name, m.position, strict=False):
            if name in self.movable and math.isfinite(pos):
                ok[name] = float(pos)
        if len(ok) != len(m.name):
            self.counts["joints_rejected"] += 1
        if ok:
            self.counts["joints"] += 1
            self.joint_pos.update(ok)
            self.joint_stamp = m.header.stamp

    def on_cmd(self, m: TrackingCommand) -> None:
        if math.isfinite(m.lean_setpoint) and math.isfinite(m.speed):
            self.cmd = m

    def on_path(self, m: Path) -> None:
        xy = np.array([[ps.pose.position.x, ps.pose.position.y] for ps in m.poses]).reshape(-1, 2)
        xy = xy[np.isfinite(xy).all(axis=1)]
        # a closed track repeats its first pose at the end (bike_sim.path_publisher)
        self.path_closed = len(xy) > 2 and bool(np.allclose(xy[0], xy[-1]))
        self.path_xy = xy[:-1] if self.path_closed else xy

    def on_prediction(self, m: Path) -> None:
        xy = np.array([[ps.pose.position.x, ps.pose.position.y] for ps in m.poses]).reshape(-1, 2)
        self.prediction_xy = xy[np.isfinite(xy).all(axis=1)]

    def on_supervisor(self, m: SupervisorStatus) -> None:
        if not (math.isfinite(m.lean_setpoint_limit) and m.lean_setpoint_limit >= 0.0
                and m.speed_limit >= 0.0):   # inf: no speed limit; NaN fails the comparison
            self.counts["supervisor_rejected"] += 1
            return
        self.counts["supervisor"] += 1
        self.supervisor, self.supervisor_t = m, time.monotonic()

    def on_plant(self, m: PlantStatus) -> None:
        self.plant, self.plant_t = m, time.monotonic()   # markers.plant_tyres checks it

    # ------------------------------------------------------------------ outputs
    def on_markers(self) -> None:
        if self.state is None:
            return
        s = self.state
        stamp = self.get_clock().now().to_msg()
        ahead = markers.path_ahead(self.path_xy, s.x, s.y,
                                   self.get_parameter("path_ahead_m").value, self.path_closed)
        out = markers.line_markers(stamp, "reference_ahead", ahead, markers.REFERENCE_COLOR)
        out += markers.line_markers(stamp, "prediction", self.prediction_xy,
                                    markers.PREDICTION_COLOR, dots=True)
        now = time.monotonic()
        sup = self.supervisor if markers.status_fresh(
            self.supervisor_t, now, self.get_parameter("supervisor_timeout_s").value) else None
        lean_limit, from_sup = markers.lean_limit_shown(
            self.get_parameter("lean_limit_rad").value,
            sup.lean_setpoint_limit if sup else None)
        cmd = self.cmd
        out += markers.lean_markers(stamp, s.x, s.y, s.psi, s.phi,
                                    cmd.lean_setpoint if cmd else None,
                                    cmd.speed if cmd else None, lean_limit, from_sup)
        text = (markers.supervisor_text(sup.mode, sup.mode_name, sup.reasons, sup.speed_limit,
                                        lean_limit if from_sup else None) if sup else None)
        out += markers.supervisor_markers(stamp, s.x, s.y, text, sup.mode if sup else None)
        truth = markers.status_fresh(self.truth_t, now, markers.TRUTH_TIMEOUT_S)
        f = self.truth if truth else s
        tyres = markers.plant_tyres(self.plant, self.plant_t, now, markers.TRUTH_TIMEOUT_S)
        if tyres is not None:   # the Whipple plant's own tyre forces
            out += markers.tyre_markers(stamp, s.x, s.y, s.psi, self.wheelbase, tyres,
                                        markers.tyre_text(tyres))
        else:
            mu = self.get_parameter("mu").value
            a_lat = markers.lateral_accel(f.v, f.phi, f.delta, self.p_sin, self.wheelbase)
            use = markers.friction_use(a_lat, mu, self.g)
            out += markers.friction_markers(stamp, s.x, s.y, s.psi, self.a_cog, use,
                                            markers.friction_text(
                                                use, a_lat, mu, "truth" if truth else "estimate"))
        self.pub_markers.publish(markers.marker_array(out))
        self.counts["markers"] += 1

    def on_diag(self) -> None:
        rejected = (self.counts["state_rejected"] + self.counts["truth_rejected"]
                    + self.counts["joints_rejected"])
        level, message = (WARN, "rejected input") if rejected else (OK, "ok")
        if self.state is None:
            level, message = WARN, "no valid state yet"
        self.pub_diag.publish(diagnostic_array(self, level, message, dict(self.counts)))

    def on_shutdown(self) -> None:
        print("viz_node summary " + json.dumps(self.counts), flush=True)


def main(args=None):
    sys.exit(run_node(VizNode, args))


if __name__ == "__main__":
    main()
