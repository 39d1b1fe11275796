<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bike_bringup</name>
  <version>0.1.0</version>
  <description>The whole node graph: the orchestration behind bike run and bike bench graph,
    node specs and real-time priorities, run evaluation.</description>
  <maintainer email="bike@example.com">Bike control team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <!-- the nodes bike run starts (their executables) -->
  <exec_depend>bike_balance</exec_depend>
  <exec_depend>bike_bag</exec_depend>
  <exec_depend>bike_can_bridge</exec_depend>
  <exec_depend>bike_common</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>bike_estimation</exec_depend>
  <exec_depend>bike_model</exec_depend>
  <exec_depend>bike_mpc</exec_depend>
  <exec_depend>bike_msgs</exec_depend>
  <exec_depend>bike_sim</exec_depend>
  <exec_depend>bike_supervisor</exec_depend>
  <exec_depend>bike_viz</exec_depend>
  <!-- launch/*.launch.xml (apt installs; bike run does not use launch) -->
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>launch_xml</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-pymap3d</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
