<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bike_can_bridge</name>
  <version>0.1.0</version>
  <description>CAN bridge between the ROS graph and the bike's motor driver, IMU and GNSS
    (python-can, cantools, the bike's DBC), a lifecycle node, and a virtual bike ECU with the
    simulated plant for tests.</description>
  <maintainer email="bike@example.com">Bike control team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>bike_common</exec_depend>
  <exec_depend>bike_model</exec_depend>
  <exec_depend>bike_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <exec_depend>python3-cantools-pip</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-can-remote-pip</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
