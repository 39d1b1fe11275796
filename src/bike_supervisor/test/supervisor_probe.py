"""Test helper process: a healthy graph's inputs to the supervisor, then the state is cut.

argv: cut_after_s total_s
Publishes IMU and joint states at 100 Hz, GNSS at 10 Hz, valid converged /bike/state at
100 Hz (until ``cut_after_s`` after the supervisor first says TRACKING), MPC and balance
statuses; records /bike/supervisor/status and the supervisor's /diagnostics. Prints one JSON
line: the mode sequence with times (s since the first status), the status rate, the last
speed limit, and the diagnostics levels seen.
"""

import json
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState, NavSatFix, NavSatStatus

from bike_common import topics
from bike_common.node import CONTROL_QOS, DEFAULT_QOS, SENSOR_QOS
from bike_msgs.msg import BalanceStatus, BikeState, MpcStatus, SupervisorStatus


def main():
    cut_after, total = float(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    node = Node("supervisor_probe")
    pubs = {
        "imu": node.create_publisher(Imu, topics.IMU, SENSOR_QOS),
        "joints": node.create_publisher(JointState, topics.JOINT_STATES, SENSOR_QOS),
        "gnss": node.create_publisher(NavSatFix, topics.GNSS, SENSOR_QOS),
        "state": node.create_publisher(BikeState, topics.STATE, CONTROL_QOS),
        "mpc": node.create_publisher(MpcStatus, topics.MPC_STATUS, DEFAULT_QOS),
        "balance": node.create_publisher(BalanceStatus, topics.BALANCE_STATUS, DEFAULT_QOS),
    }
    modes, stamps, diag = [], [], []
    t_tracking = None
    last = {}

    def on_status(m):
        nonlocal t_tracking
        now = time.monotonic()
        stamps.append(now)
        last.update(speed_limit=m.speed_limit, lean_limit=m.lean_setpoint_limit,
                    reasons=list(m.reasons), session=m.session, arm_seq=m.arm_seq)
        if not modes or modes[-1][1] != m.mode_name:
            modes.append([now, m.mode_name, list(m.reasons)])
        if m.mode_name == "TRACKING" and t_tracking is None:
            t_tracking = now

    def on_diag(m):
        for s in m.status:
            if s.hardware_id == "supervisor":
                diag.append([int(s.level[0]) if isinstance(s.level, bytes) else int(s.level),
                             s.message])

    node.create_subscription(SupervisorStatus, topics.SUPERVISOR_STATUS, on_status,
                             DEFAULT_QOS)
    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diag, DEFAULT_QOS)
    k = 0

    def tick():  # the 100 Hz stimulus of a healthy graph
        nonlocal k
        k += 1
        now = time.monotonic()
        pubs["imu"].publish(Imu())
        pubs["joints"].publish(JointState())
        cut = t_tracking is not None and now - t_tracking > cut_after
        if not cut:
            s = BikeState(valid=True, v=4.0)
            s.covariance[0] = s.covariance[9] = 0.01        # 0.1 m std
            s.covariance[36] = 1e-5                          # 0.18 deg std
            pubs["state"].publish(s)
        pubs["balance"].publish(BalanceStatus(state=BalanceStatus.STATE_OK))
        if k % 10 == 0:
            fix = NavSatFix()
            fix.status.status = NavSatStatus.STATUS_FIX
            pubs["gnss"].publish(fix)
            pubs["mpc"].publish(MpcStatus(status=MpcStatus.STATUS_SOLVED))

    node.create_timer(0.01, tick)
    t_end = time.monotonic() + total
    while time.monotonic() < t_end:
        rclpy.spin_once(node, timeout_sec=0.01)
    t0 = stamps[0] if stamps else 0.0
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 2 else 0.0
    print(json.dumps({"modes": [[round(t - t0, 3), n, r] for t, n, r in modes],
                      "rate_hz": rate, "last": last, "diag": diag}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
