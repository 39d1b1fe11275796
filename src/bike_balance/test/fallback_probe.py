"""Test helper process: balance_node's fallback and the supervisor's lean limit, end to end.

Phases (states and IMU at 100 Hz, stamped with the node clock; tracking 0.05 rad at 10 Hz;
a supervisor status in TRACKING with lean limit 0.01 rad at 20 Hz):

  warmup   <=10 s  as good, until 10 BalanceStatus messages came back (everything matched)
  good      1.0 s  valid states + IMU (upright: no rates, gravity on z)
  nostate   0.6 s  IMU only (the estimator is gone)
  noimu     0.4 s  nothing

For each phase: BalanceStatus states seen, the largest |lean setpoint|, enabled / disabled
commands. Prints one JSON line.
"""

import json
import time

import rclpy
from rclpy.node import Node
from sensor_msgs.msg import Imu

from bike_common import topics
from bike_common.node import CONTROL_QOS, DEFAULT_QOS, SENSOR_QOS
from bike_msgs.msg import (
    BalanceStatus,
    BikeState,
    SteerRateCommand,
    SupervisorStatus,
    TrackingCommand,
)

PHASES = [("warmup", 10.0), ("good", 1.0), ("nostate", 0.6), ("noimu", 0.4)]


def main():
    rclpy.init()
    node = Node("fallback_probe")
    clock = node.get_clock()
    pub_state = node.create_publisher(BikeState, topics.STATE, CONTROL_QOS)
    pub_imu = node.create_publisher(Imu, topics.IMU, SENSOR_QOS)
    pub_track = node.create_publisher(TrackingCommand, topics.TRACKING_CMD, CONTROL_QOS)
    pub_sup = node.create_publisher(SupervisorStatus, topics.SUPERVISOR_STATUS, DEFAULT_QOS)
    phase = {"name": None}
    rec = {n: {"states": {}, "max_sp": 0.0, "enabled": 0, "disabled": 0} for n, _ in PHASES}
    # warmup (not a result): states and IMU until balance's status reaches this probe, so the
    # phases below start with every subscription matched (at most 10 s)

    def on_status(m):
        if phase["name"]:
            r = rec[phase["name"]]
            r["states"][str(m.state)] = r["states"].get(str(m.state), 0) + 1
            r["max_sp"] = max(r["max_sp"], abs(m.lean_setpoint))

    def on_cmd(m):
        if phase["name"]:
            rec[phase["name"]]["enabled" if m.enable else "disabled"] += 1

    node.create_subscription(BalanceStatus, topics.BALANCE_STATUS, on_status, DEFAULT_QOS)
    node.create_subscription(SteerRateCommand, topics.STEER_RATE_CMD, on_cmd, CONTROL_QOS)
    t_wait = time.monotonic() + 20.0
    while pub_state.get_subscription_count() == 0 and time.monotonic() < t_wait:
        rclpy.spin_once(node, timeout_sec=0.05)
    k = 0
    for name, dur in PHASES:
        phase["name"] = name
        t_end = time.monotonic() + dur
        nxt = time.monotonic()
        while time.monotonic() < t_end:
            if name == "warmup" and sum(rec["warmup"]["states"].values()) >= 10:
                break
            now = clock.now().to_msg()
            if name != "noimu":
                imu = Imu()
                imu.header.stamp = now
                imu.linear_acceleration.z = 9.82
                pub_imu.publish(imu)
            if name in ("warmup", "good"):
                s = BikeState(valid=True, v=4.0)
                s.header.stamp = now
                pub_state.publish(s)
            if k % 5 == 0:
                st = SupervisorStatus(mode=SupervisorStatus.MODE_TRACKING, mode_name="TRACKING",
                                      speed_limit=float("inf"), lean_setpoint_limit=0.01)
                pub_sup.publish(st)
            if k % 10 == 0:
                tc = TrackingCommand(lean_setpoint=0.05, speed=4.0)
                tc.header.stamp = now
                pub_track.publish(tc)
            k += 1
            nxt += 0.01   # the 100 Hz stimulus rate
            while True:
                left = nxt - time.monotonic()
                rclpy.spin_once(node, timeout_sec=max(0.0, min(left, 0.005)))
                if left <= 0:
                    break
    print(json.dumps(rec), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
