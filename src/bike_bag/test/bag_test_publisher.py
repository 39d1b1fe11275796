"""Test graph for the recorder tests (started as its own process; needs rclpy).

Publishes a latched nav_msgs/Path once at start, then waits until every periodic topic has
``--subscribers`` subscriptions (the recorders), touches ``--ready`` and publishes for
``--duration`` s: /bike/imu, /bike/joint_states, /bike/state, /bike/cmd/steer_rate at 100 Hz,
/bike/tracking_cmd, /bike/gnss, /bike/mpc/status at 10 Hz, and a late topic
/bike/balance/status (100 Hz) created ``--late-after`` s into the run, published once it has
subscribers. Touches ``--path-published`` once the latched path is out. At the end it waits
until every reliable sample is acknowledged by every subscriber (in their queues), then writes
``{topic: published count}`` to ``--out`` (JSON) and exits 0.
"""

import argparse
import json
import time
from pathlib import Path

import rclpy
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
from rclpy.duration import Duration
from sensor_msgs.msg import Imu, JointState, NavSatFix

from bike_common import topics
from bike_common.node import CONTROL_QOS, DEFAULT_QOS, LATCHED_QOS, SENSOR_QOS
from bike_msgs.msg import BalanceStatus, BikeState, MpcStatus, SteerRateCommand, TrackingCommand


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--ready", required=True)
    ap.add_argument("--path-published", default=None)
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--late-after", type=float, default=1.0)
    ap.add_argument("--subscribers", type=int, default=1)
    ap.add_argument("--wait-timeout", type=float, default=30.0)
    a = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node("bag_test_publisher")
    counts = {}

    path_pub = node.create_publisher(PathMsg, topics.REFERENCE_PATH, LATCHED_QOS)
    path = PathMsg()
    path.header.frame_id = "map"
    for i in range(50):
        ps = PoseStamped()
        ps.header.frame_id = "map"
        ps.pose.position.x = float(i)
        ps.pose.orientation.w = 1.0
        path.poses.append(ps)
    path_pub.publish(path)
    counts[topics.REFERENCE_PATH] = 1
    if a.path_published:
        Path(a.path_published).write_text("ok")

    fast = {
        topics.IMU: (node.create_publisher(Imu, topics.IMU, SENSOR_QOS), Imu),
        topics.JOINT_STATES: (node.create_publisher(JointState, topics.JOINT_STATES,
                                                    SENSOR_QOS), JointState),
        topics.STATE: (node.create_publisher(BikeState, topics.STATE, CONTROL_QOS), BikeState),
        topics.STEER_RATE_CMD: (node.create_publisher(SteerRateCommand, topics.STEER_RATE_CMD,
                                                      CONTROL_QOS), SteerRateCommand),
    }
    slow = {
        topics.TRACKING_CMD: (node.create_publisher(TrackingCommand, topics.TRACKING_CMD,
                                                    CONTROL_QOS), TrackingCommand),
        topics.GNSS: (node.create_publisher(NavSatFix, topics.GNSS, SENSOR_QOS), NavSatFix),
        topics.MPC_STATUS: (node.create_publisher(MpcStatus, topics.MPC_STATUS, DEFAULT_QOS),
                            MpcStatus),
    }
    pubs = [p for p, _ in list(fast.values()) + list(slow.values())]
    deadline = time.monotonic() + a.wait_timeout
    while time.monotonic() < deadline:
        if all(p.get_subscription_count() >= a.subscribers for p in pubs):
            break
        rclpy.spin_once(node, timeout_sec=0.02)
    else:
        print("publisher: subscribers did not appear", flush=True)
    # The writers see the readers first; each reader matches its writer a moment later, and
    # what it receives before that is dropped (seen under CPU load: one recorder missed the
    # first ~70 ms of every topic). Give the readers' side time to match before publishing.
    settle = time.monotonic() + 0.5
    while time.monotonic() < settle:
        rclpy.spin_once(node, timeout_sec=0.02)
    Path(a.ready).write_text(str(time.time()))
    for t in list(fast) + list(slow):
        counts[t] = 0
    late = {"pub": None, "count": 0}
    t0 = time.monotonic()
    tick = {"i": 0}

    def on_timer():
        i = tick["i"]
        tick["i"] += 1
        stamp = node.get_clock().now().to_msg()
        for t, (pub, cls) in fast.items():
            msg = cls()
            msg.header.stamp = stamp
            if cls is BikeState:
                msg.x = float(i)
                msg.valid = True
            pub.publish(msg)
            counts[t] += 1
        if i % 10 == 0:
            for t, (pub, cls) in slow.items():
                msg = cls()
                msg.header.stamp = stamp
                pub.publish(msg)
                counts[t] += 1
        elapsed = time.monotonic() - t0
        if late["pub"] is None and elapsed >= a.late_after:
            late["pub"] = node.create_publisher(BalanceStatus, topics.BALANCE_STATUS,
                                                DEFAULT_QOS)
            counts[topics.BALANCE_STATUS] = 0
        lp = late["pub"]
        if lp is not None and (lp.get_subscription_count() >= a.subscribers
                               or elapsed >= a.late_after + 2.0):
            msg = BalanceStatus()
            msg.header.stamp = stamp
            lp.publish(msg)
            counts[topics.BALANCE_STATUS] += 1

    timer = node.create_timer(0.01, on_timer)
    while time.monotonic() - t0 < a.duration:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_timer(timer)
    # every reliable sample in the recorders' queues (best-effort writers return at once)
    everyone = [path_pub, *pubs] + ([late["pub"]] if late["pub"] is not None else [])
    acked = all(p.wait_for_all_acked(Duration(seconds=10)) for p in everyone)
    if not acked:
        print("publisher: not every sample was acknowledged within 10 s", flush=True)
    Path(a.out).write_text(json.dumps(counts))
    print(f"publisher: published {counts}", flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
