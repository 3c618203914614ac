<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>csom_mapper</name>
  <version>0.1.0</version>
  <description>
    Constructive self-organizing map (CSOM) world modelling for search-and-rescue
    robots: waypoints and victims linked by accessibility, learned online, with a
    PyBullet debris world, rosbag2 record/replay and an offline evaluation.
  </description>
  <maintainer email="csom@example.org">csom_mapper developers</maintainer>
  <license>Apache-2.0</license>

  <!-- the compiled hot paths (csom_mapper/core/_speedups.c; optional: without them the
       Python code serves) need the Python headers and a C compiler -->
  <build_depend>python3-dev</build_depend>
  <!-- the typed interfaces (msg_defs/csom_msgs), built first: docs/interfaces.md says how -->
  <depend>csom_msgs</depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
