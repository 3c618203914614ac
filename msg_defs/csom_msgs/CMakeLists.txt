# csom_mapper's typed interfaces (docs/interfaces.md). Built by colcon in a ROS workspace, and
# by `make` into the venv on a pip install (tools/build_interfaces.py).
cmake_minimum_required(VERSION 3.16)
project(csom_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(nav_msgs REQUIRED)
find_package(rcl_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/GraphNode.msg"
  "msg/GraphEdge.msg"
  "msg/Graph.msg"
  "msg/Victim.msg"
  "msg/VictimArray.msg"
  "msg/VictimEvent.msg"
  "msg/VictimRecord.msg"
  "msg/Map.msg"
  "msg/TeamPacket.msg"
  "srv/GetGraph.srv"
  "srv/GetVictims.srv"
  "srv/PlanVictimRoute.srv"
  "srv/SetVictimState.srv"
  "srv/GetMap.srv"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs nav_msgs rcl_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
