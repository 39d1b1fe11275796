"""Test helper process: 100 Hz valid states stamped with the node clock (and a 10 Hz tracking
command) to balance_node for ``--duration`` s; records, for each enabled command, its header
stamp minus the stamp of the state it answers (ms). Prints one JSON line ``{"ages_ms": [..]}``.
"""

import argparse
import json
import time

import rclpy
from rclpy.node import Node

from bike_common import topics
from bike_common.node import CONTROL_QOS, stamp_to_ns
from bike_msgs.msg import BikeState, SteerRateCommand, TrackingCommand


def main():
    from bike_common.realtime import apply_realtime

    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=2.0)
    args = ap.parse_args()
    apply_realtime()
    rclpy.init()
    node = Node("release_probe")
    clock = node.get_clock()
    pub_state = node.create_publisher(BikeState, topics.STATE, CONTROL_QOS)
    pub_track = node.create_publisher(TrackingCommand, topics.TRACKING_CMD, CONTROL_QOS)
    ages = []

    def on_cmd(msg):
        if msg.enable and stamp_to_ns(msg.state_stamp) > 0:
            ages.append((stamp_to_ns(msg.header.stamp) - stamp_to_ns(msg.state_stamp)) * 1e-6)

    node.create_subscription(SteerRateCommand, topics.STEER_RATE_CMD, on_cmd, CONTROL_QOS)
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline and (pub_state.get_subscription_count() == 0 or
                                           node.count_publishers(topics.STEER_RATE_CMD) == 0):
        rclpy.spin_once(node, timeout_sec=0.05)
    k = 0
    t_next = t0 = time.monotonic()
    while time.monotonic() < t0 + args.duration:
        if time.monotonic() >= t_next:
            t_next += 0.01
            m = BikeState(valid=True, v=14.0 / 3.6, phi=0.01)
            m.header.stamp = clock.now().to_msg()
            pub_state.publish(m)
            if k % 10 == 0:
                tc = TrackingCommand(lean_setpoint=0.0, speed=14.0 / 3.6)
                tc.header.stamp = clock.now().to_msg()
                pub_track.publish(tc)
            k += 1
        rclpy.spin_once(node, timeout_sec=max(0.0, min(0.005, t_next - time.monotonic())))
    end = time.monotonic() + 0.2
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.02)
    print(json.dumps({"sent": k, "ages_ms": ages}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
