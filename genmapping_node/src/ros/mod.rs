//! The ROS 2 node on ros2-client, the only code that knows ROS 2 exists: the node itself
//! ([`node`]), its DDS participant and QoS ([`dds`]), the parameter services ([`params`]), the
//! start-up from parameters ([`launch`]) and the test peer that plays bags onto DDS ([`peer`]).
//! Everything that is plain Rust over messages lives in [`crate::frontend`].

pub mod dds;
pub mod launch;
pub mod node;
pub mod params;
pub mod peer;
