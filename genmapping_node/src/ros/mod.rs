//! The ROS 2 node. So far: its TF buffer (plain Rust; ros2-client arrives with the node).

pub mod tf;
