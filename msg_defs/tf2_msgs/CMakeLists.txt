# tf2_msgs/TFMessage for a pip install, where no wheel provides tf2_msgs (docs/interfaces.md).
# Only TFMessage is defined: it is all /tf and /tf_static carry; its fields are the upstream
# package's, so its type hash matches (test/test_build_interfaces.py checks it).
cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
