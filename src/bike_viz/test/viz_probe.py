"""Test helper process for viz_node: feeds it a state, joints, a path and a command (and one
state and one joint message it must reject), and reports what it published.

The supervisor's status in three phases: none until a marker array says ``supervisor: no
status``, then DEGRADED (with three statuses it must reject in between) until a marker array
shows it, then none again until the text goes back to ``supervisor: no status``.

argv: timeout_s. Prints one JSON line when every output has been seen or the timeout ran out.
"""

import json
import math
import sys
import time

import rclpy
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from bike_common import topics
from bike_common.node import CONTROL_QOS, DEFAULT_QOS, LATCHED_QOS, SENSOR_QOS
from bike_msgs.msg import BikeState, SupervisorStatus, TrackingCommand

#: the status published in the second phase
SUPERVISOR = dict(mode=SupervisorStatus.MODE_DEGRADED, mode_name="DEGRADED",
                  reasons=["gnss_lost"], speed_limit=3.0, lean_setpoint_limit=math.radians(10.0))
NO_STATUS = "supervisor: no status"
STATE = dict(x=3.0, y=-1.0, psi=0.6, v=4.0, phi=0.2, phi_dot=0.1, delta=0.05, delta_dot=0.0)
#: the truth steers more than the estimate (the friction use is the truth's)
TRUTH = {**STATE, "delta": 0.1}


def main():
    timeout = float(sys.argv[1])
    rclpy.init()
    node = Node("viz_probe")
    seen: dict = {}

    def supervisor_text(msg):
        return next((m.text for m in msg.markers if m.ns == "supervisor_mode"), None)

    def keep(name):
        def cb(msg):
            if name == "markers":
                text = supervisor_text(msg)
                if text == NO_STATUS:
                    seen.setdefault("markers_stale" if "markers_status" in seen
                                    else "markers_no_status", msg)
                elif text is not None and "markers_no_status" in seen:
                    seen.setdefault("markers_status", msg)
                if not any(m.ns == "reference_ahead" and m.points for m in msg.markers):
                    return   # before the latched path arrived
            seen.setdefault(name, msg)
            if name == "tf" and len(msg.transforms) >= 2:
                seen["tf_joints"] = msg
        return cb

    node.create_subscription(TFMessage, topics.TF, keep("tf"), DEFAULT_QOS)
    node.create_subscription(TFMessage, topics.TF_STATIC, keep("tf_static"), LATCHED_QOS)
    node.create_subscription(Odometry, topics.ODOM, keep("odom"), DEFAULT_QOS)
    node.create_subscription(Odometry, topics.GROUND_TRUTH_ODOM, keep("truth"), DEFAULT_QOS)
    node.create_subscription(String, topics.ROBOT_DESCRIPTION, keep("description"), LATCHED_QOS)
    node.create_subscription(MarkerArray, topics.MARKERS, keep("markers"), DEFAULT_QOS)
    pub_state = node.create_publisher(BikeState, topics.STATE, CONTROL_QOS)
    pub_truth = node.create_publisher(BikeState, topics.GROUND_TRUTH, DEFAULT_QOS)
    pub_joints = node.create_publisher(JointState, topics.JOINT_STATES, SENSOR_QOS)
    pub_cmd = node.create_publisher(TrackingCommand, topics.TRACKING_CMD, CONTROL_QOS)
    pub_path = node.create_publisher(Path, topics.REFERENCE_PATH, LATCHED_QOS)
    pub_sup = node.create_publisher(SupervisorStatus, topics.SUPERVISOR_STATUS, DEFAULT_QOS)
    path = Path()
    path.header.frame_id = topics.MAP_FRAME
    for k in range(60):
        ps = PoseStamped()
        ps.pose.position.x, ps.pose.position.y = 3.0 + 0.5 * k, -1.0
        path.poses.append(ps)
    pub_path.publish(path)
    sent = {"bad": 0, "bad_supervisor": 0}

    def feed():
        if pub_state.get_subscription_count() == 0:
            return
        good = BikeState(valid=True, **STATE)
        good.header.frame_id = topics.MAP_FRAME
        good.covariance = [0.0] * 64
        good.covariance[0], good.covariance[9] = 0.04, 0.09     # var x, var y
        sent["ticks"] = sent.get("ticks", 0) + 1
        if sent["bad"] < 3 and sent["ticks"] % 2 == 0:
            # in a tick of their own: the node reads /bike/state best effort, depth 1
            pub_state.publish(BikeState(valid=True, **{**STATE, "phi": math.nan}))
            pub_joints.publish(JointState(name=["handlebar"], position=[0.1]))
            sent["bad"] += 1
            return
        pub_joints.publish(JointState(name=[topics.JOINT_STEER, topics.JOINT_REAR_WHEEL],
                                      position=[0.05, 1.0]))
        pub_state.publish(good)
        pub_truth.publish(BikeState(valid=True, **TRUTH))
        pub_cmd.publish(TrackingCommand(lean_setpoint=0.1, speed=4.0))
        if "markers_no_status" in seen and ("markers_status" not in seen
                                            or sent["bad_supervisor"] < 3):
            if sent["bad_supervisor"] < 3 and sent["ticks"] % 3 == 0:
                pub_sup.publish(SupervisorStatus(**{**SUPERVISOR,
                                                    "lean_setpoint_limit": math.nan}))
                sent["bad_supervisor"] += 1
            else:
                pub_sup.publish(SupervisorStatus(**SUPERVISOR))

    node.create_timer(0.05, feed)
    want = {"tf", "tf_joints", "tf_static", "odom", "truth", "description", "markers",
            "markers_no_status", "markers_status", "markers_stale"}
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end and not (want <= set(seen) and sent["bad"] == 3):
        rclpy.spin_once(node, timeout_sec=0.05)
    hashes = sorted({str(i.topic_type_hash) for i in node.get_publishers_info_by_topic(
        topics.TF)})
    out = {"missing": sorted(want - set(seen)), "tf_type_hash": hashes, "bad_sent": sent["bad"],
           "bad_supervisor_sent": sent["bad_supervisor"]}
    if "tf_joints" in seen:
        out["tf"] = [{"parent": t.header.frame_id, "child": t.child_frame_id,
                      "xyz": [t.transform.translation.x, t.transform.translation.y,
                              t.transform.translation.z],
                      "q": [t.transform.rotation.x, t.transform.rotation.y,
                            t.transform.rotation.z, t.transform.rotation.w]}
                     for t in seen["tf_joints"].transforms]
    if "tf_static" in seen:
        out["tf_static"] = [[t.header.frame_id, t.child_frame_id]
                            for t in seen["tf_static"].transforms]
    if "odom" in seen:
        o = seen["odom"]
        out["odom"] = {"frame": o.header.frame_id, "child": o.child_frame_id,
                       "pose_cov_xx": o.pose.covariance[0], "pose_cov_yy": o.pose.covariance[7],
                       "vx": o.twist.twist.linear.x}
    if "truth" in seen:
        out["truth_frame"] = seen["truth"].header.frame_id
    if "description" in seen:
        out["description"] = seen["description"].data
    if "markers" in seen:
        out["marker_ns"] = sorted({m.ns for m in seen["markers"].markers})
        ref = [m for m in seen["markers"].markers if m.ns == "reference_ahead"]
        out["reference_points"] = len(ref[0].points) if ref else 0
    for phase in ("markers_no_status", "markers_status", "markers_stale"):
        if phase in seen:
            ms = seen[phase].markers
            sup = next(m for m in ms if m.ns == "supervisor_mode")
            out[phase] = {
                "ns": sorted({m.ns for m in ms}), "text": sup.text,
                "friction_text": next((m.text for m in ms if m.ns == "friction_text"), None),
                "rgb": [sup.color.r, sup.color.g, sup.color.b],
                # height of the tips of the lean_limits arrows (cos of the bound shown)
                "limit_tip_z": sorted(m.points[1].z for m in ms if m.ns == "lean_limits")}
    print(json.dumps(out), flush=True)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
