//! ROS 2 message types used by the GenMapping node, as serde structs whose fields follow the
//! `.msg` definitions in order, so that CDR (de)serialization is byte-exact with rclcpp/rclpy.

pub mod builtin_interfaces;
pub mod geometry_msgs;
pub mod sensor_msgs;
pub mod std_msgs;
