//! The ROS 2 node. So far its plain-Rust parts: the TF buffer and the camera-set sync
//! (ros2-client arrives with the node).

pub mod sync;
pub mod tf;
