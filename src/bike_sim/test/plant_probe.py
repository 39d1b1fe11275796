"""Test helper process: counts the plant's topics and optionally commands it.

argv: duration_s mode   (mode: listen | zero | nan)
Prints one JSON line: counts per topic, last PlantStatus fields.
"""

import json
import math
import sys
import time

import rclpy
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState, NavSatFix

from bike_common import topics
from bike_common.node import CONTROL_QOS, DEFAULT_QOS, SENSOR_QOS
from bike_msgs.msg import BikeState, PlantStatus, SteerRateCommand


def main():
    duration, mode = float(sys.argv[1]), sys.argv[2]
    rclpy.init()
    node = Node("plant_probe")
    counts = {}
    first = {}
    status = {}

    def counter(name):
        def cb(msg):
            counts[name] = counts.get(name, 0) + 1
            first.setdefault(name, time.monotonic())
            if name == topics.PLANT_STATUS:
                status.update(fallen=msg.fallen, rejected=msg.commands_rejected,
                              received=msg.commands_received, sim_time=msg.sim_time,
                              fall_reason=msg.fall_reason)
                # the tyres' friction use: the largest of the statuses (None: NaN, no tyres)
                for wheel in ("rear", "front"):
                    v = getattr(msg, f"friction_use_{wheel}")
                    key = f"friction_use_{wheel}"
                    status[key] = (None if v != v
                                   else max(v, status.get(key) or 0.0))
        return cb

    for name, typ, qos in ((topics.IMU, Imu, SENSOR_QOS),
                           (topics.JOINT_STATES, JointState, SENSOR_QOS),
                           (topics.GNSS, NavSatFix, SENSOR_QOS),
                           (topics.GROUND_TRUTH, BikeState, DEFAULT_QOS),
                           (topics.PLANT_STATUS, PlantStatus, DEFAULT_QOS)):
        node.create_subscription(typ, name, counter(name), qos)
    pub = node.create_publisher(SteerRateCommand, topics.STEER_RATE_CMD, CONTROL_QOS)
    sent = 0

    def send():
        nonlocal sent
        if mode == "listen" or pub.get_subscription_count() == 0:
            return
        m = SteerRateCommand(enable=True)
        m.steer_rate = math.nan if (mode == "nan" and sent % 2 == 0) else 0.0
        pub.publish(m)
        sent += 1

    node.create_timer(0.01, send)
    t_end = time.monotonic() + duration
    while time.monotonic() < t_end and not status.get("fallen"):
        rclpy.spin_once(node, timeout_sec=0.01)
    now = time.monotonic()
    rates = {k: (counts[k] - 1) / (now - first[k]) for k in counts if counts[k] > 1}
    print(json.dumps({"counts": counts, "rates": rates, "status": status, "sent": sent}),
          flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
