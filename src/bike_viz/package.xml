<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bike_viz</name>
  <version>0.1.0</version>
  <description>The bike as ROS tools (RViz, Foxglove) see it: /tf and /tf_static after REP 105,
    nav_msgs/Odometry of the estimate and the truth, the URDF on /robot_description and
    visualization_msgs markers of the reference ahead, the MPC prediction, the lean setpoint,
    the supervisor's mode and the friction use.</description>
  <maintainer email="bike@example.com">Bike control team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>bike_common</exec_depend>
  <exec_depend>bike_model</exec_depend>
  <exec_depend>bike_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
