"""Test helper process for estimator_node: compares /bike/state with /sim/ground_truth and
optionally injects malformed sensor messages on the plant's topics.

argv: duration_s mode   (mode: track | inject)
Prints one JSON line: state rate and counts, estimation errors against the ground truth (pairs
of equal stamps, after the estimate became valid plus a settling second), stamp order, and the
last /diagnostics values of estimator_node.
"""

import copy
import json
import math
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState, NavSatFix, NavSatStatus

from bike_common import topics
from bike_common.node import CONTROL_QOS, DEFAULT_QOS, SENSOR_QOS, stamp_to_ns
from bike_msgs.msg import BikeState

SETTLE_S = 1.0
#: the probe injects nothing in its last QUIET_END_S seconds (see inject)
QUIET_END_S = 1.0


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _shift(stamp, dt):
    from builtin_interfaces.msg import Time

    ns = stamp_to_ns(stamp) + int(dt * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def main():
    duration, mode = float(sys.argv[1]), sys.argv[2]
    rclpy.init()
    node = Node("estimator_probe")
    truth = {}                 # stamp ns -> (x, y, psi, phi)
    states = []                # (wall, stamp ns, valid, x, y, psi, phi)
    diag = {}
    last = {"imu": None, "gnss": None}

    def on_state(m):
        states.append((time.monotonic(), stamp_to_ns(m.header.stamp), m.valid, m.x, m.y,
                       m.psi, m.phi))

    def on_truth(m):
        truth[stamp_to_ns(m.header.stamp)] = (m.x, m.y, m.psi, m.phi)

    def on_diag(m):
        for s in m.status:
            if s.hardware_id == "estimator_node":
                diag.clear()
                diag.update({kv.key: kv.value for kv in s.values})
                diag["_message"] = s.message

    def on_imu(m):
        if m.header.frame_id == topics.IMU_FRAME:
            last["imu"] = m

    def on_gnss(m):
        if m.header.frame_id == "gnss_link":
            last["gnss"] = m

    node.create_subscription(BikeState, topics.STATE, on_state, CONTROL_QOS)
    node.create_subscription(BikeState, topics.GROUND_TRUTH, on_truth, DEFAULT_QOS)
    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diag, DEFAULT_QOS)
    node.create_subscription(Imu, topics.IMU, on_imu, SENSOR_QOS)
    node.create_subscription(NavSatFix, topics.GNSS, on_gnss, SENSOR_QOS)
    pub_imu = node.create_publisher(Imu, topics.IMU, SENSOR_QOS)
    pub_js = node.create_publisher(JointState, topics.JOINT_STATES, SENSOR_QOS)
    pub_gnss = node.create_publisher(NavSatFix, topics.GNSS, SENSOR_QOS)
    injected = {}
    k = [0]

    def inject():
        """One bad message per call, cycling through the kinds (injected frame ids differ
        from the plant's so the probe does not feed them back to itself)."""
        imu, fix = last["imu"], last["gnss"]
        if mode != "inject" or imu is None or fix is None or not any(s[2] for s in states):
            return
        if time.monotonic() > t_end - QUIET_END_S:
            # the last second injects nothing: everything injected has reached the estimator
            # and been counted before the test stops it (a joints message injected in the
            # run's last milliseconds was once still queued: counted 24 of 25)
            return
        kind = k[0] % 12
        k[0] += 1
        st = imu.header.stamp
        if kind in (0, 1, 2, 3, 4):
            m = copy.deepcopy(imu)
            m.header.frame_id = "probe"
            if kind == 0:
                m.angular_velocity.x = math.nan
                name = "imu_nan"
            elif kind == 1:
                m.linear_acceleration.z = math.inf
                name = "imu_inf"
            elif kind == 2:
                m.header.stamp = _shift(st, -0.2)       # out of order, inside the window
                name = "imu_out_of_order"
            elif kind == 3:
                m.header.stamp = _shift(st, -3.0)       # far too late
                name = "imu_late"
            else:
                m.header.stamp = _shift(st, 30.0)       # from the future
                name = "imu_future"
            pub_imu.publish(m)
        elif kind in (5, 6, 7, 8):
            m = JointState()
            m.header.stamp = _shift(st, 0.001)
            m.header.frame_id = "probe"
            if kind == 5:
                m.name = [topics.JOINT_STEER, topics.JOINT_REAR_WHEEL]
                m.position = [0.01]                      # fewer entries than names
                name = "joints_short"
            elif kind == 6:
                m.name = ["foo", "bar"]
                m.position = [1.0, 2.0]
                m.velocity = [1.0, 2.0]
                name = "joints_missing_names"
            elif kind == 7:
                m.name = [topics.JOINT_STEER, topics.JOINT_REAR_WHEEL]
                m.position = [math.nan, 0.0]
                m.velocity = [0.0, math.inf]
                name = "joints_nan"
            else:
                m.name = [topics.JOINT_STEER]
                m.position = [0.0]
                m.header.stamp.sec, m.header.stamp.nanosec = 0, 0
                name = "joints_zero_stamp"
            pub_js.publish(m)
        else:
            m = copy.deepcopy(fix)
            m.header.frame_id = "probe"
            m.header.stamp = _shift(st, 0.001)
            if kind == 9:
                m.latitude = math.nan
                name = "gnss_nan"
            elif kind == 10:
                m.latitude += 20.0 / 111_000.0          # a 20 m jump
                name = "gnss_jump"
            else:
                m.status.status = NavSatStatus.STATUS_NO_FIX
                name = "gnss_no_fix"
            pub_gnss.publish(m)
        injected[name] = injected.get(name, 0) + 1

    t_end = time.monotonic() + duration
    node.create_timer(0.023, inject)
    while time.monotonic() < t_end:
        rclpy.spin_once(node, timeout_sec=0.01)

    valid = [s for s in states if s[2]]
    out = {"states": len(states), "valid": len(valid), "injected": injected, "diag": diag}
    if valid:
        t_valid = valid[0][0]
        # rate over the valid part, leaving out the last 0.5 s
        win = [s for s in valid if t_valid + 0.5 <= s[0] <= time.monotonic() - 0.5]
        if len(win) > 1:
            out["rate_hz"] = (len(win) - 1) / (win[-1][0] - win[0][0])
        # the stamps of valid states (what the controllers use) strictly increase; a watchdog
        # prediction (valid=false, published when the IMU is late by more than imu_timeout_s)
        # runs on with the wall clock and may be stamped after the late sample that follows
        stamps = [s[1] for s in valid]
        out["stamps_increasing"] = all(b > a for a, b in zip(stamps, stamps[1:], strict=False))
        out["stale_published"] = len(states) - len(valid)
        err_pos, err_psi, err_phi = [], [], []
        for w, ns, _v, x, y, psi, phi in valid:
            if w < t_valid + SETTLE_S or ns not in truth:
                continue
            tx, ty, tpsi, tphi = truth[ns]
            err_pos.append(math.hypot(x - tx, y - ty))
            err_psi.append(abs(_wrap(psi - tpsi)))
            err_phi.append(abs(phi - tphi))
        out["matched"] = len(err_pos)
        if err_pos:
            out["max_pos_m"] = max(err_pos)
            out["max_psi_deg"] = math.degrees(max(err_psi))
            out["max_phi_deg"] = math.degrees(max(err_phi))
    print(json.dumps(out), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
