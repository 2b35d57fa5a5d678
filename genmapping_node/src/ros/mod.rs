//! The ROS 2 node. So far its plain-Rust parts: image decoding, the TF buffer and the
//! camera-set sync (ros2-client arrives with the node).

pub mod image;
pub mod sync;
pub mod tf;
