<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bike_mpc</name>
  <version>0.1.0</version>
  <description>Path-tracking MPC of the riderless bicycle (Persson et al., Sec. IV-B, Eq. 20-23,
    Table III): prediction model Eq. 21 discretised with ZOH, sparse OSQP QP built once and
    updated per step, reference extraction in the bike frame (Eq. 22), soft output bounds,
    solver-failure fallback. Pure-Python core; the 10 Hz ROS node wraps it.</description>
  <maintainer email="bike@example.com">Bike control team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>bike_model</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>bike_common</exec_depend>
  <exec_depend>bike_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>bike_balance</exec_depend>
  <exec_depend>python3-cvxpy-pip</exec_depend>
  <exec_depend>python3-osqp-pip</exec_depend>
  <!-- osqp comes from pip (requirements.txt); cvxpy is only used by the benchmark -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
