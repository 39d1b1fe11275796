<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bike_estimation</name>
  <version>0.1.0</version>
  <description>State estimation for the riderless bicycle: an extended Kalman filter (filterpy)
    fusing IMU, steering encoder, rear wheel speed and GNSS, with delayed-measurement handling,
    NaN rejection and chi-square innovation gating. Pure-Python core; a thin ROS node wraps it.</description>
  <maintainer email="bike@example.com">bike team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>bike_common</exec_depend>
  <exec_depend>bike_model</exec_depend>
  <exec_depend>bike_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>bike_balance</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>python3-filterpy-pip</exec_depend>
  <exec_depend>python3-pymap3d</exec_depend>
  <!-- filterpy and pymap3d come from pip (requirements.txt); rosdep keys may be missing on apt -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
