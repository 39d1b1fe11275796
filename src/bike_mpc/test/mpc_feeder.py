"""Test helper process for mpc_node: publishes a reference path and a BikeState at 100 Hz
that rides along it at the nominal speed, and records what the node publishes.

argv: duration_s mode    (mode: follow | bad | replace)

- follow: a 16 m open path; the bike starts 2.0 m along it (ahead of reference index 0) and
  rides past the end.
- bad: first a 1-pose path, a path with NaN and a path of repeated poses (NO_PATH phase),
  then the valid path; every 4th state has NaN and every 8th an impossible lean; after 2.5 s
  one more bad path.
- replace: path A, then after 2 s path B 200 m away; the bike jumps to 20 m along B.

Prints one JSON line: command and status records.
"""

import json
import math
import sys
import time

import rclpy
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rclpy.node import Node

from bike_common import topics
from bike_common.node import CONTROL_QOS, DEFAULT_QOS, LATCHED_QOS
from bike_msgs.msg import BikeState, MpcStatus, TrackingCommand

V, TS = 14.0 / 3.6, 0.1


def path_msg(rows) -> Path:
    path = Path()
    path.header.frame_id = "map"
    for k, (psi, x, y) in enumerate(rows):
        ps = PoseStamped()
        ps.header.frame_id = "map"
        ps.header.stamp.sec, ps.header.stamp.nanosec = divmod(k * 100_000_000, 1_000_000_000)
        ps.pose.position.x, ps.pose.position.y = float(x), float(y)
        ps.pose.orientation.z, ps.pose.orientation.w = math.sin(psi / 2), math.cos(psi / 2)
        path.poses.append(ps)
    return path


def line(length, x0=0.0, y0=0.0):
    n = int(length / (V * TS)) + 1
    return [(0.0, x0 + k * V * TS, y0) for k in range(n)]


def main():
    duration, mode = float(sys.argv[1]), sys.argv[2]
    rclpy.init()
    node = Node("mpc_feeder")
    pub_path = node.create_publisher(Path, topics.REFERENCE_PATH, LATCHED_QOS)
    pub_state = node.create_publisher(BikeState, topics.STATE, CONTROL_QOS)
    cmds, stats = [], []
    t_start = time.monotonic()

    def on_cmd(m):
        cmds.append([time.monotonic() - t_start, int(m.mode), m.speed, m.lean_setpoint])

    def on_status(m):
        stats.append([time.monotonic() - t_start, int(m.status), m.progress,
                      int(m.rejected_states), int(m.rejected_paths), m.solver_status])

    node.create_subscription(TrackingCommand, topics.TRACKING_CMD, on_cmd, CONTROL_QOS)
    node.create_subscription(MpcStatus, topics.MPC_STATUS, on_status, DEFAULT_QOS)

    # wait for the node (its subscriptions) before publishing anything
    while pub_path.get_subscription_count() == 0 or pub_state.get_subscription_count() == 0:
        rclpy.spin_once(node, timeout_sec=0.05)
        if time.monotonic() - t_start > 20.0:
            print(json.dumps({"error": "mpc_node not discovered"}))
            return 1
    path_a = line(16.0)
    # (time after start, path rows) to publish; the bike pose: s along the active path
    plan = [(0.0, path_a)]
    bad = [[(0.0, 0.0, 0.0)], [(0.0, 0.0, 0.0), (0.0, math.nan, 0.0), (0.0, 1.0, 0.0)],
           [(0.0, 1.0, 2.0)] * 5]
    if mode == "bad":
        plan = [(0.3 * i, rows) for i, rows in enumerate(bad)] + [(1.2, path_a),
                                                                  (3.7, bad[0])]
    elif mode == "replace":
        plan = [(0.0, path_a), (2.0, line(60.0, 0.0, 200.0))]
    s0, y_line, t_path = 2.0, 0.0, None
    t0 = time.monotonic()
    sent = 0
    next_tick = t0
    while time.monotonic() - t0 < duration:
        now = time.monotonic() - t0
        while plan and plan[0][0] <= now:
            rows = plan.pop(0)[1]
            pub_path.publish(path_msg(rows))
            if len(rows) > 5 and all(math.isfinite(r[1]) for r in rows):
                if t_path is not None:  # replace: jump to 20 m along the new path
                    s0, y_line = 20.0, rows[0][2]
                t_path = now
        if t_path is not None or mode == "bad":
            ride = now - (t_path if t_path is not None else now)
            m = BikeState(valid=True)
            m.header.frame_id = "map"
            m.header.stamp = node.get_clock().now().to_msg()
            m.x, m.y, m.v = s0 + V * ride, y_line, V
            if mode == "bad" and sent % 4 == 3:
                m.phi = math.nan
            elif mode == "bad" and sent % 8 == 1:
                m.phi = 2573.0  # finite but impossible (rad): a diverged filter
            pub_state.publish(m)
            sent += 1
        next_tick += 0.01
        rclpy.spin_once(node, timeout_sec=max(0.0, next_tick - time.monotonic()))
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps({"cmds": cmds, "stats": stats, "states_sent": sent}))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
