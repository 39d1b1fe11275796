<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bike_bag</name>
  <version>0.1.0</version>
  <description>
    MCAP recording of the bike graph (rosbag2-compatible ros2 profile: ros2msg schemas with
    dependencies, CDR messages, offered QoS in the channel metadata, chunks closed at least
    once a second), replay with original timing and /clock, salvage of killed recordings and
    `bike record`, `bike replay`, `bike bag info|salvage`. The format, schema, QoS, chunking,
    salvage and timing modules never import rclpy.
  </description>
  <maintainer email="bike@example.com">bike team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>bike_common</exec_depend>
  <exec_depend>bike_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <!-- mcap and mcap-ros2-support come from requirements/python.txt (pip) -->

  <!-- live_view: the Foxglove WebSocket server (PyPI only: rosdep/bike.yaml) -->
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <!-- view_client: a headless Foxglove WebSocket client (the view variant of bike bench graph) -->
  <exec_depend>python3-websocket</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>std_msgs</test_depend>
  <test_depend>sensor_msgs</test_depend>
  <test_depend>nav_msgs</test_depend>
  <test_depend>geometry_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
