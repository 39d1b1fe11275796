<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bike_balance</name>
  <version>0.1.0</version>
  <description>
    Balance controller of the riderless bicycle (Persson et al., Sec. IV-A): discrete real PID
    (Eq. 13/17) at 100 Hz with anti-windup, steer-rate saturation, steer-angle protection and
    bumpless setpoint changes, and the PSO tuner of Eq. 15-16. The core never imports rclpy.
  </description>
  <maintainer email="bike@example.com">bike team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>bike_model</exec_depend>
  <exec_depend>bike_common</exec_depend>
  <exec_depend>bike_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <depend>python3-numpy</depend>
  <depend>python3-scipy</depend>
  <depend>python3-yaml</depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
