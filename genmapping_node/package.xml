<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>genmapping_node</name>
  <version>0.1.0</version>
  <description>Online HD mapping from surround cameras through live Inverse Perspective Mapping and an OpenStreetMap prior (GenMapping), as a ROS 2 node written in Rust.</description>
  <maintainer email="genmapping@example.invalid">GenMapping maintainers</maintainer>
  <license>Apache-2.0</license>

  <depend>genmapping_msgs</depend>

  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <export>
    <!-- colcon-ros-cargo builds it with cargo; the messages are serde types of our own. -->
    <build_type>ament_cargo</build_type>
  </export>
</package>
