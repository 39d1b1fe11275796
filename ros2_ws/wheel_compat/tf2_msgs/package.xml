<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.0.1</version>
  <description>Stand-in for ROS 2 Jazzy's tf2_msgs where ROS comes from the PyPI wheels (they
    have no tf2_msgs): only TFMessage, with the same definition, so its type hash is real ROS 2's.
    Built only where /opt/ros/jazzy has no tf2_msgs (the Makefile adds this directory then).</description>
  <maintainer email="bike@example.com">Bike control team</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
