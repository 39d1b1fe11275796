"""bike_viz.messages and bike_viz.markers without a graph: what each message carries."""

import math

import numpy as np
import pytest
from visualization_msgs.msg import Marker

from bike_common import frames, topics
from bike_model.urdf import bike_joints
from bike_viz import markers, messages

P, B = math.sin(math.radians(72.95)), 1.080   # Table I


def test_base_transform_carries_position_heading_and_lean():
    state = [3.0, -2.0, 0.8, 4.0, 0.25, 0.0, 0.05, 0.0]
    t = messages.base_transform(None, state)
    assert (t.header.frame_id, t.child_frame_id) == (topics.ODOM_FRAME, topics.BASE_FRAME)
    tr, q = t.transform.translation, t.transform.rotation
    assert (tr.x, tr.y, tr.z) == (3.0, -2.0, 0.0)
    assert (q.x, q.y, q.z, q.w) == pytest.approx(frames.quat_yaw_lean(0.8, 0.25))


def test_static_transforms_map_odom_identity_and_the_fixed_joints():
    joints = bike_joints(imu_xyz=(0.3, 0.0, 0.6), gnss_xyz=(0.2, 0.0, 1.1))
    ts = {(t.header.frame_id, t.child_frame_id): t for t in messages.static_transforms(None,
                                                                                        joints)}
    assert set(ts) == {("map", "odom"), ("fork_link", "front_wheel_link"),
                       ("base_link", "rear_frame_link"), ("base_link", "imu_link"),
                       ("base_link", "gnss_link")}
    m = ts[("map", "odom")].transform
    assert (m.translation.x, m.translation.y, m.rotation.w) == (0.0, 0.0, 1.0)
    imu = ts[("base_link", "imu_link")].transform.translation
    assert (imu.x, imu.y, imu.z) == (0.3, 0.0, 0.6)


def test_joint_transforms_only_for_the_joints_given():
    joints = bike_joints()
    ts = messages.joint_transforms(None, joints, {"steer": 0.2})
    assert [(t.header.frame_id, t.child_frame_id) for t in ts] == [("base_link", "fork_link")]
    both = messages.joint_transforms(None, joints, {"steer": 0.2, "rear_wheel": 1.0})
    wheel = next(t for t in both if t.child_frame_id == "rear_wheel_link").transform
    # rolling about base_link's y by 1 rad, at the hub (0, 0, r)
    assert wheel.translation.z == topics.WHEEL_RADIUS_M
    assert (wheel.rotation.y, wheel.rotation.w) == pytest.approx((math.sin(0.5), math.cos(0.5)))


def test_odometry_of_the_estimate_and_of_the_truth():
    cov = np.diag([0.04, 0.09, 0.01, 0.02, 0.0025, 0.003, 1e-4, 0.01]).reshape(-1)
    state = [1.0, 2.0, 0.3, 4.0, 0.1, -0.2, 0.05, 0.0]
    m = messages.odometry(None, state, cov, P, B)
    assert (m.header.frame_id, m.child_frame_id) == ("odom", "base_link")
    f = frames.FLAT_VARIANCE   # every variance's floor (bike_common.frames)
    assert m.pose.covariance[0] == pytest.approx(0.04 + f)                  # x
    assert m.pose.covariance[35] == pytest.approx(0.01 + f)                 # yaw
    assert m.pose.covariance[21] == pytest.approx(0.0025 + f)               # roll
    assert m.twist.twist.linear.x == 4.0 and m.twist.twist.angular.x == 0.2
    assert m.twist.covariance[0] == pytest.approx(0.02 + f)                 # vx = v
    truth = messages.odometry(None, state, None, P, B, frame_id="map")
    assert truth.header.frame_id == "map" and not any(truth.pose.covariance)


def test_path_ahead_on_a_straight_and_around_a_closed_track():
    line = np.column_stack([np.arange(0.0, 100.0, 1.0), np.zeros(100)])
    ahead = markers.path_ahead(line, 10.2, 0.5, 5.0)
    assert ahead[0] == pytest.approx([10.0, 0.0]) and ahead[-1] == pytest.approx([15.0, 0.0])
    assert len(markers.path_ahead(line, 98.0, 0.0, 20.0)) == 2     # an open path ends
    ring = np.column_stack([np.cos(np.linspace(0, 2 * np.pi, 100, endpoint=False)),
                            np.sin(np.linspace(0, 2 * np.pi, 100, endpoint=False))]) * 10.0
    around = markers.path_ahead(ring, 10.0, -0.5, 10.0, closed=True)  # starts near index 99
    assert around[0] == pytest.approx(ring[99]) and around[1] == pytest.approx(ring[0])
    assert len(markers.path_ahead(np.zeros((0, 2)), 0, 0, 5.0)) == 0


def test_lean_arrows_point_along_the_leaned_up_direction():
    assert markers.lean_up(0.0, 0.3) == pytest.approx((0.0, math.sin(0.3), math.cos(0.3)))
    assert markers.lean_up(0.7, 0.2) == pytest.approx(
        tuple(frames.rotate(frames.quat_yaw_lean(0.7, 0.2), (0, 0, 1))))
    ms = markers.lean_markers(None, 5.0, 1.0, 0.0, 0.05, 0.2, 4.0, math.pi / 6)
    by_ns = {}
    for m in ms:
        by_ns.setdefault(m.ns, []).append(m)
    tip = by_ns["lean_setpoint"][0].points[1]
    assert (tip.x, tip.y, tip.z) == pytest.approx(
        (5.0, 1.0 + markers.ARROW_M * math.sin(0.2), markers.ARROW_M * math.cos(0.2)))
    assert len(by_ns["lean_limits"]) == 2
    assert by_ns["lean_text"][0].text == "lean +2.9 deg, setpoint +11.5 deg, v 14.4 km/h"


def test_a_line_of_fewer_than_two_points_deletes_the_marker():
    (m,) = markers.line_markers(None, "prediction", np.zeros((1, 2)), markers.PREDICTION_COLOR)
    assert m.action == Marker.DELETE
    ms = markers.line_markers(None, "prediction", np.array([[0, 0], [1, 1.0]]),
                              markers.PREDICTION_COLOR, dots=True)
    assert [m.type for m in ms] == [Marker.LINE_STRIP, Marker.SPHERE_LIST]


def test_supervisor_text_names_the_mode_its_reasons_and_the_binding_limits():
    assert markers.supervisor_text(1, "TRACKING") == "TRACKING"
    assert markers.supervisor_text(2, "DEGRADED", ["gnss_lost"]) == "DEGRADED (gnss_lost)"
    assert markers.supervisor_text(3, "STOPPING", ["state_lost", "imu_lost"], 2.5,
                                   math.radians(4.0)) == \
        "STOPPING (state_lost, imu_lost)\nv <= 9.0 km/h, lean <= 4.0 deg"
    assert markers.supervisor_text(2, "DEGRADED", (), math.inf, 0.0) == "DEGRADED\nlean <= 0.0 deg"
    assert markers.supervisor_text(5, "") == "ESTOP" and markers.supervisor_text(9, "") == "mode 9"


def test_supervisor_colours_by_mode_and_red_without_a_status():
    def rgb(mode):
        c = markers.supervisor_color(mode)
        return (c.r, c.g, c.b)
    green, yellow, orange, grey, red = (
        (c.r, c.g, c.b) for c in (markers.GREEN, markers.YELLOW, markers.ORANGE, markers.GREY,
                                  markers.RED))
    assert [rgb(m) for m in range(6)] == [yellow, green, yellow, orange, grey, red]
    assert rgb(None) == red and rgb(17) == red
    assert len({green, yellow, orange, grey, red}) == 5


def test_supervisor_marker_says_no_status_in_red_when_the_status_is_stale():
    assert not markers.status_fresh(None, 100.0)
    assert markers.status_fresh(99.6, 100.0) and not markers.status_fresh(99.5, 100.0)
    assert markers.status_fresh(99.0, 100.0, timeout=2.0)
    (m,) = markers.supervisor_markers(None, 2.0, 3.0, "TRACKING", 1)
    assert (m.ns, m.type, m.text) == ("supervisor_mode", Marker.TEXT_VIEW_FACING, "TRACKING")
    assert (m.pose.position.x, m.pose.position.y) == (2.0, 3.0)
    assert m.pose.position.z > markers.ARROW_M + 0.3          # above lean_text
    assert (m.color.r, m.color.g, m.color.b) == (markers.GREEN.r, markers.GREEN.g,
                                                 markers.GREEN.b)
    (stale,) = markers.supervisor_markers(None, 2.0, 3.0, None, 1)
    assert stale.text == markers.NO_STATUS_TEXT == "supervisor: no status"
    assert (stale.color.r, stale.color.g) == (markers.RED.r, markers.RED.g)


def test_lean_limits_show_the_supervisors_limit_only_when_tighter():
    mpc = math.pi / 6
    assert markers.lean_limit_shown(mpc, None) == (mpc, False)
    assert markers.lean_limit_shown(mpc, mpc) == (mpc, False)
    assert markers.lean_limit_shown(mpc, 1.0) == (mpc, False)
    assert markers.lean_limit_shown(mpc, math.radians(10.0)) == (math.radians(10.0), True)
    ms = markers.lean_markers(None, 0.0, 0.0, 0.0, 0.0, None, None, math.radians(10.0), True)
    limits = [m for m in ms if m.ns == "lean_limits"]
    assert [m.points[1].y for m in limits] == pytest.approx(
        [markers.ARROW_M * math.sin(math.radians(10.0)),
         -markers.ARROW_M * math.sin(math.radians(10.0))])
    assert all(m.color == markers.SUPERVISOR_LIMIT_COLOR for m in limits)
    grey = markers.lean_markers(None, 0.0, 0.0, 0.0, 0.0, None, None, mpc)
    assert all(m.color == markers.MPC_LIMIT_COLOR for m in grey if m.ns == "lean_limits")


def test_lateral_accel_is_v_times_the_point_mass_yaw_rate():
    v, phi, delta = 4.0, 0.2, 0.05
    psi_dot = v * P * math.tan(delta) / (B * math.cos(phi))
    assert markers.yaw_rate(v, phi, delta, P, B) == pytest.approx(psi_dot)
    # the heading rate of base_link's twist: wz = psi_dot cos(phi)
    wz = frames.body_twist([0, 0, 0, v, phi, 0, delta, 0], P, B)[5]
    assert markers.yaw_rate(v, phi, delta, P, B) * math.cos(phi) == pytest.approx(wz)
    assert markers.lateral_accel(v, phi, delta, P, B) == pytest.approx(v * psi_dot)
    assert markers.lateral_accel(v, -phi, -delta, P, B) == pytest.approx(-v * psi_dot)
    # a steady turn of radius R at 14 km/h: a = v^2 / R with psi_dot = v / R
    v, r = 14 / 3.6, 10.0
    delta = math.atan(B / (P * r))          # upright: psi_dot = v p tan(delta) / b = v / R
    assert markers.lateral_accel(v, 0.0, delta, P, B) == pytest.approx(v * v / r)


def test_friction_use_against_mu_g_and_its_colour_bands():
    g = 9.82
    assert markers.friction_use(0.5 * 0.7 * g, 0.7, g) == pytest.approx(0.5)
    assert markers.friction_use(-0.7 * g, 0.7, g) == pytest.approx(1.0)
    assert markers.friction_use(math.nan, 0.7, g) == math.inf
    assert markers.friction_color(0.0) == markers.GREEN
    assert markers.friction_color(0.69) == markers.GREEN
    assert markers.friction_color(0.7) == markers.YELLOW
    assert markers.friction_color(0.89) == markers.YELLOW
    assert markers.friction_color(0.9) == markers.RED
    assert markers.friction_color(1.5) == markers.RED
    assert markers.friction_color(math.nan) == markers.RED


def test_friction_markers_disc_below_the_cog_and_the_text():
    text = markers.friction_text(0.4213, -2.894, 0.7, "truth")
    assert text == "friction use 0.42 (a_lat 2.89 m/s^2, mu 0.70, truth)"
    disc, label = markers.friction_markers(None, 1.0, 2.0, math.pi / 2, 0.473, 0.95, text)
    assert (disc.ns, disc.type, label.ns, label.type) == (
        "friction_use", Marker.CYLINDER, "friction_text", Marker.TEXT_VIEW_FACING)
    assert (disc.pose.position.x, disc.pose.position.y) == pytest.approx((1.0, 2.473))
    assert disc.scale.x == disc.scale.y == markers.FRICTION_DISC_M and disc.scale.z < 0.05
    assert (disc.color.r, disc.color.g, disc.color.b) == (markers.RED.r, markers.RED.g,
                                                          markers.RED.b)
    assert label.text == text and label.color == markers.RED
    # the texts stack: lean_text below friction_text below supervisor_mode
    assert markers.ARROW_M + 0.3 < markers.FRICTION_TEXT_Z < markers.SUPERVISOR_TEXT_Z


def test_tyre_markers_put_one_disc_per_wheel_at_its_contact_point():
    """The plant's per-wheel friction use: the rear disc at the rear contact point, the front
    one a wheelbase ahead along the heading, each in its own colour band; the text names both
    and takes the worse wheel's colour."""
    uses = {"rear": 0.31, "front": 0.93}
    text = markers.tyre_text(uses)
    assert text == "friction use rear 0.31 front 0.93 (plant tyres)"
    rear, front, label = markers.tyre_markers(None, 1.0, 2.0, math.pi / 2, 1.0, uses, text)
    assert (rear.ns, rear.id, front.ns, front.id) == ("friction_use", 0, "friction_use", 1)
    assert (rear.pose.position.x, rear.pose.position.y) == pytest.approx((1.0, 2.0))
    assert (front.pose.position.x, front.pose.position.y) == pytest.approx((1.0, 3.0))
    assert (rear.color.r, rear.color.g, rear.color.b) == (markers.GREEN.r, markers.GREEN.g,
                                                          markers.GREEN.b)
    assert (front.color.r, front.color.g, front.color.b) == (markers.RED.r, markers.RED.g,
                                                             markers.RED.b)
    assert label.ns == "friction_text" and label.text == text and label.color == markers.RED


def test_plant_tyres_only_from_a_fresh_status_with_finite_figures():
    from bike_msgs.msg import PlantStatus

    m = PlantStatus(friction_use_rear=0.2, friction_use_front=0.5)
    assert markers.plant_tyres(m, 10.0, 10.3, 0.5) == {"rear": 0.2, "front": 0.5}
    assert markers.plant_tyres(m, 10.0, 10.6, 0.5) is None          # stale
    assert markers.plant_tyres(None, None, 10.0, 0.5) is None        # none yet
    nan = PlantStatus(friction_use_rear=math.nan, friction_use_front=math.nan)
    assert markers.plant_tyres(nan, 10.0, 10.1, 0.5) is None        # point mass, CAN bridge
    neg = PlantStatus(friction_use_rear=-1.0, friction_use_front=0.5)
    assert markers.plant_tyres(neg, 10.0, 10.1, 0.5) is None
