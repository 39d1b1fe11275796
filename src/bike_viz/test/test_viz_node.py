"""viz_node in its own process against a probe: /tf, /tf_static, odometry, the robot description
and the markers it derives from the graph's topics, and the inputs it rejects."""

import json
import math
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from bike_common import frames
from bike_common.rosenv import executable
from bike_common.waiting import wait_until
from bike_viz import markers

pytestmark = pytest.mark.ros
PROBE = Path(__file__).with_name("viz_probe.py")
#: tf2_msgs/msg/TFMessage's type hash in ROS 2 Jazzy (its rosidl type description, as listed by
#: type-hash tables of Jazzy tooling): the stand-in of ros2_ws/wheel_compat must equal it
TF_MESSAGE_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"


def test_viz_node_publishes_frames_odometry_description_and_markers(procs, ros_env):
    viz = procs.start("viz", [executable("bike_viz", "viz_node"), "--ros-args",
                              "-p", "imu_xyz:=[0.3, 0.0, 0.6]", "-p", "path_ahead_m:=10.0",
                              "-p", "mu:=0.5"],
                      env=ros_env)
    probe = procs.start("probe", [sys.executable, PROBE, "30"], env=ros_env)
    probe.popen.wait(timeout=60)
    out = json.loads(probe.log_text().strip().splitlines()[-1])
    assert out["missing"] == [], (out, viz.log_text())

    assert TF_MESSAGE_HASH in out["tf_type_hash"][0]
    tf = {(t["parent"], t["child"]): t for t in out["tf"]}
    base = tf[("odom", "base_link")]
    assert base["xyz"] == pytest.approx([3.0, -1.0, 0.0])
    assert base["q"] == pytest.approx(list(frames.quat_yaw_lean(0.6, 0.2)))
    assert {("base_link", "fork_link"), ("base_link", "rear_wheel_link")} <= set(tf)
    assert tf[("base_link", "fork_link")]["q"] != pytest.approx([0, 0, 0, 1])   # steered 0.05 rad
    assert ["map", "odom"] in out["tf_static"] and ["base_link", "imu_link"] in out["tf_static"]

    assert (out["odom"]["frame"], out["odom"]["child"]) == ("odom", "base_link")
    # the state's variances, with every variance's 1e-9 floor (bike_common.frames)
    assert (out["odom"]["pose_cov_xx"], out["odom"]["pose_cov_yy"]) == pytest.approx(
        (0.04 + frames.FLAT_VARIANCE, 0.09 + frames.FLAT_VARIANCE), rel=1e-12)
    assert out["odom"]["vx"] == 4.0 and out["truth_frame"] == "map"

    robot = ET.fromstring(out["description"])
    movable = {j.get("name") for j in robot.iter("joint") if j.get("type") != "fixed"}
    assert movable == {"steer", "rear_wheel"}
    imu = next(j for j in robot.iter("joint") if j.find("child").get("link") == "imu_link")
    assert [float(v) for v in imu.find("origin").get("xyz").split()] == [0.3, 0.0, 0.6]

    assert {"reference_ahead", "prediction", "lean_setpoint", "lean_limits",
            "lean_text"} <= set(out["marker_ns"])
    # path points every 0.5 m from the bike's position: 10 m ahead is 21 points
    assert out["reference_points"] == 21

    # the supervisor's mode: none yet, then DEGRADED with its limits, then none for 0.5 s
    red, yellow = ([c.r, c.g, c.b] for c in (markers.RED, markers.YELLOW))
    before, status, stale = out["markers_no_status"], out["markers_status"], out["markers_stale"]
    assert "supervisor_mode" in before["ns"] and "supervisor_mode" in status["ns"]
    assert before["text"] == stale["text"] == "supervisor: no status"
    assert before["rgb"] == pytest.approx(red) and stale["rgb"] == pytest.approx(red)
    assert status["text"] == "DEGRADED (gnss_lost)\nv <= 10.8 km/h, lean <= 10.0 deg"
    assert status["rgb"] == pytest.approx(yellow)
    # lean_limits: the supervisor's 10 deg while its status is fresh, the MPC's 30 deg without
    assert status["limit_tip_z"] == pytest.approx([math.cos(math.radians(10.0))] * 2)
    assert before["limit_tip_z"] == pytest.approx([math.cos(math.pi / 6)] * 2)
    assert stale["limit_tip_z"] == pytest.approx([math.cos(math.pi / 6)] * 2)
    # friction use of the truth (v 4 m/s, lean 0.2, steer 0.1 rad): v psi_dot / (mu g)
    assert {"friction_use", "friction_text"} <= set(status["ns"])
    assert status["friction_text"] == "friction use 0.30 (a_lat 1.45 m/s^2, mu 0.50, truth)"

    assert viz.stop() == 0, viz.log_text()
    line = wait_until(lambda: next((ln for ln in viz.log_text().splitlines()
                                    if ln.startswith("viz_node summary ")), None), 5.0)
    counts = json.loads(line.split(" ", 2)[2])
    # counted, not published (a best-effort depth-1 reader may also miss one of them)
    assert out["bad_sent"] == 3
    assert 1 <= counts["state_rejected"] <= 3 and 1 <= counts["joints_rejected"] <= 3
    assert counts["state"] >= 1 and counts["tf"] == counts["state"]
    assert out["bad_supervisor_sent"] == 3
    assert 1 <= counts["supervisor_rejected"] <= 3 and counts["supervisor"] >= 1


def test_refuses_a_bad_wheel_radius(procs, ros_env):
    p = procs.start("viz", [executable("bike_viz", "viz_node"), "--ros-args",
                            "-p", "wheel_radius:=-1.0"], env=ros_env)
    assert p.popen.wait(timeout=20) == 2
    assert "wheel_radius" in p.log_text()
