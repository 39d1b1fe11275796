<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bike_supervisor</name>
  <version>0.1.0</version>
  <description>
    Safety supervisor of the riderless bicycle: modes STARTUP, TRACKING, DEGRADED, STOPPING,
    STOPPED, ESTOP decided from the freshness and rates of the inputs, the nodes' status and
    diagnostics and the estimator's covariance, and the command gate's speed and lean-setpoint
    limits (docs/safety.md). The core never imports rclpy.
  </description>
  <maintainer email="bike@example.com">bike team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>bike_common</exec_depend>
  <exec_depend>bike_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
