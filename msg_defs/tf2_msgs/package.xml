<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.36.0</version>
  <description>
    The TFMessage of ROS 2's tf2_msgs, for installs that lack it (no ROS 2 Jazzy wheel
    provides tf2_msgs): the same name and fields, so its type hash (RIHS01) is the real one.
    Built by csom_mapper's `make` only where no tf2_msgs is installed; a ROS workspace uses
    the real package.
  </description>
  <maintainer email="csom@example.org">csom_mapper developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
