cmake_minimum_required(VERSION 3.8)
project(genmapping_msgs)

# The Rust crate in this folder (Cargo.toml, src/) mirrors these messages as serde types;
# colcon builds only the C++/Python interfaces from here.

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/MapElement.msg"
  "msg/MapElementArray.msg"
  "msg/Timing.msg"
  DEPENDENCIES std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)

ament_package()
