//! The node's front end in plain Rust: ROS messages in (image decoding, the TF buffer,
//! camera-set sync, calibration, pose and heading, diagnostics), pipeline jobs to the
//! inference worker, and the map back out as ROS messages (element tracking, conversion).
//! The node ([`crate::ros`]) and `genmapping replay` ([`replay`]) share all of it.

pub mod convert;
pub mod heading;
pub mod image;
pub mod ingest;
pub mod replay;
pub mod sync;
pub mod tf;
pub mod topics;
pub mod tracker;
pub mod worker;
