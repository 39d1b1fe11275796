"""Test helper process for estimator_node in lockstep: plays the lockstep plant and the MPC
around it, and loses one answer the way a reader that matched late loses it.

Tick 0 (a stamp on the MPC's grid) is fused and its state published; the estimator then waits
for the MPC's answer to it before fusing tick 1. That answer never comes (lost); the plant sends
tick 1 again, as it does after ``LOCKSTEP_RESEND_S`` without an answer; the estimator must then
publish the state of tick 0 again (so the MPC answers it again), not wait for good. The MPC's
answer (a status that commands nothing) then lets tick 1 through.

argv: timeout_s. Prints one JSON line: the stamps of the states seen after each step.
"""

import json
import sys
import time

import rclpy
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState

from bike_common import topics
from bike_common.node import CONTROL_PUB_QOS, CONTROL_QOS, SENSOR_QOS, stamp_to_ns
from bike_msgs.msg import BikeState, MpcStatus

BASE_NS = 1000 * 1_000_000_000    # on the MPC's grid (bike_common.lockstep.MPC_GRID_NS)
TICK_NS = 10_000_000              # the plant's 100 Hz tick
RESEND_S = 0.3                    # a tick not answered is sent again (the plant: 1 s)


def _stamp(ns):
    from builtin_interfaces.msg import Time

    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def main():
    timeout = float(sys.argv[1])
    rclpy.init()
    node = Node("estimator_lockstep_probe")
    pub_imu = node.create_publisher(Imu, topics.IMU, SENSOR_QOS)
    pub_joints = node.create_publisher(JointState, topics.JOINT_STATES, SENSOR_QOS)
    pub_mpc = node.create_publisher(MpcStatus, topics.MPC_STATUS, CONTROL_PUB_QOS)
    states = []
    sub_state = node.create_subscription(
        BikeState, topics.STATE, lambda m: states.append(stamp_to_ns(m.header.stamp)),
        CONTROL_QOS)

    def spin_until(cond, what, resend=None):
        """Spin until ``cond()``; ``resend()`` every RESEND_S meanwhile (the samples go best
        effort, as the plant's: one sent before the reader's side matched is gone)."""
        end = time.monotonic() + timeout
        again = time.monotonic() + RESEND_S
        while not cond():
            if time.monotonic() > end:
                print(json.dumps({"error": f"timed out waiting for {what}", "states": states}))
                sys.exit(1)
            if resend is not None and time.monotonic() > again:
                resend()
                again = time.monotonic() + RESEND_S
            rclpy.spin_once(node, timeout_sec=0.05)

    # matched at the DDS level (each writer with its reader), not only seen in the graph
    spin_until(lambda: (pub_imu.get_subscription_count() >= 1
                        and pub_joints.get_subscription_count() >= 1
                        and pub_mpc.get_subscription_count() >= 1
                        and sub_state.get_publisher_count() >= 1), "the estimator's endpoints")

    def tick(k):
        ns = BASE_NS + k * TICK_NS
        j = JointState()
        j.header.stamp = _stamp(ns)
        j.name = [topics.JOINT_STEER, topics.JOINT_REAR_WHEEL]
        j.position, j.velocity = [0.0, 0.0], [0.0, 5.0 / 0.35]
        pub_joints.publish(j)
        m = Imu()
        m.header.stamp = _stamp(ns)
        m.linear_acceleration.z = 9.81
        m.orientation_covariance[0] = -1.0
        pub_imu.publish(m)
        return ns

    out = {}
    t0 = tick(0)
    spin_until(lambda: t0 in states, "the state of tick 0", lambda: tick(0))
    out["after_tick0"] = list(states)
    n0 = states.count(t0)
    # tick 1 waits behind the MPC's answer to tick 0, which is lost; the plant sends it again
    t1 = tick(1)
    spin_until(lambda: states.count(t0) > n0, "the state of tick 0 again", lambda: tick(1))
    out["after_resend"] = list(states)
    status = MpcStatus()
    status.header.stamp = _stamp(t0)
    status.status = MpcStatus.STATUS_NO_STATE   # nothing commanded: the whole answer
    pub_mpc.publish(status)
    spin_until(lambda: t1 in states, "the state of tick 1")
    out["after_answer"] = list(states)
    out["base_ns"], out["tick_ns"] = BASE_NS, TICK_NS
    print(json.dumps(out), flush=True)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
