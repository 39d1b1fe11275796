"""Test helper process for the live view: publishes a valid /bike/state (x = 7.5, y = -2.0,
psi = 0.4, phi = 0.1) at 20 Hz until it is stopped."""

import rclpy
from rclpy.node import Node

from bike_common import topics
from bike_common.node import CONTROL_QOS
from bike_msgs.msg import BikeState


def main():
    rclpy.init()
    node = Node("live_view_probe")
    pub = node.create_publisher(BikeState, topics.STATE, CONTROL_QOS)

    def send():
        m = BikeState(valid=True, x=7.5, y=-2.0, psi=0.4, v=4.0, phi=0.1)
        m.header.frame_id = topics.MAP_FRAME
        m.header.stamp = node.get_clock().now().to_msg()
        pub.publish(m)

    node.create_timer(0.05, send)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
