//! The ROS 2 node: its plain-Rust parts (image decoding, the TF buffer, camera-set sync, the
//! input state, element tracking, message conversion, the inference worker) and the DDS side
//! on ros2-client ([`node`], [`dds`], [`params`]), the only code that knows ROS 2 exists.

pub mod convert;
pub mod dds;
pub mod heading;
pub mod image;
pub mod ingest;
pub mod launch;
pub mod node;
pub mod params;
pub mod peer;
pub mod replay;
pub mod sync;
pub mod tf;
pub mod topics;
pub mod tracker;
pub mod worker;
