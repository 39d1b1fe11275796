"""Test probe (own process): counts the bridge's sensor topics, commands steer and speed for a
while, then stops commanding, and records /diagnostics. Writes a JSON result file.

usage: can_probe.py OUT.json --duration 6 --steer-from 1.0 --steer-for 2.0 --steer-rate 0.05
"""

from __future__ import annotations

import argparse
import json
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState, NavSatFix

from bike_common import topics
from bike_common.node import CONTROL_QOS, DEFAULT_QOS, SENSOR_QOS
from bike_msgs.msg import SteerRateCommand, TrackingCommand


class Probe(Node):
    def __init__(self, a):
        super().__init__("can_probe")
        self.a = a
        self.t0 = time.monotonic()
        self.arrivals = {"imu": [], "joints": [], "gnss": []}
        self.samples = {}
        self.diag = []
        self.create_subscription(Imu, topics.IMU, lambda m: self._got("imu", m), SENSOR_QOS)
        self.create_subscription(JointState, topics.JOINT_STATES,
                                 lambda m: self._got("joints", m), SENSOR_QOS)
        self.create_subscription(NavSatFix, topics.GNSS, lambda m: self._got("gnss", m),
                                 SENSOR_QOS)
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._diag, DEFAULT_QOS)
        self.pub_steer = self.create_publisher(SteerRateCommand, topics.STEER_RATE_CMD,
                                               CONTROL_QOS)
        self.pub_track = self.create_publisher(TrackingCommand, topics.TRACKING_CMD,
                                               CONTROL_QOS)
        self.steer_sent = []
        self.create_timer(0.01, self._steer)
        self.create_timer(0.1, self._track)

    def now(self) -> float:
        return time.monotonic() - self.t0

    def _got(self, key, m):
        self.arrivals[key].append(self.now())
        if key not in self.samples:
            if key == "imu":
                self.samples[key] = {"frame_id": m.header.frame_id,
                                     "acc_z": m.linear_acceleration.z,
                                     "orientation_covariance0": m.orientation_covariance[0],
                                     "gyro_cov": m.angular_velocity_covariance[0]}
            elif key == "joints":
                self.samples[key] = {"name": list(m.name), "velocity": list(m.velocity),
                                     "frame_id": m.header.frame_id}
            else:
                self.samples[key] = {"lat": m.latitude, "lon": m.longitude,
                                     "status": m.status.status, "frame_id": m.header.frame_id,
                                     "cov_type": m.position_covariance_type,
                                     "cov": list(m.position_covariance)}

    def _diag(self, m):
        for s in m.status:
            if s.hardware_id == "can_bridge_node":
                self.diag.append({"t": self.now(), "level": s.level[0], "message": s.message})

    def _in_window(self) -> bool:
        t = self.now()
        return self.a.steer_from <= t < self.a.steer_from + self.a.steer_for

    def _steer(self):
        if self._in_window():
            m = SteerRateCommand()
            m.header.stamp = self.get_clock().now().to_msg()
            m.steer_rate = self.a.steer_rate
            m.enable = True
            self.pub_steer.publish(m)
            self.steer_sent.append(self.now())

    def _track(self):
        if self._in_window():
            m = TrackingCommand()
            m.header.stamp = self.get_clock().now().to_msg()
            m.speed = self.a.speed
            self.pub_track.publish(m)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--steer-from", type=float, default=1.5)
    ap.add_argument("--steer-for", type=float, default=2.0)
    ap.add_argument("--steer-rate", type=float, default=0.05)
    ap.add_argument("--speed", type=float, default=3.9)
    a = ap.parse_args()
    rclpy.init()
    node = Probe(a)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    try:
        while node.now() < a.duration:
            ex.spin_once(timeout_sec=0.01)
    finally:
        res = {"arrivals": node.arrivals, "samples": node.samples, "diag": node.diag,
               "steer_sent": [node.steer_sent[0], node.steer_sent[-1]] if node.steer_sent
               else []}
        with open(a.out, "w") as f:
            json.dump(res, f)
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
