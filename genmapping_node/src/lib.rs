//! GenMapping: online HD maps from surround cameras through live Inverse Perspective Mapping
//! and an OpenStreetMap prior.
//!
//! Plain Rust over plain data; only `ros/` (the node) knows ROS 2 exists and only `model/` and
//! `train/` know Burn exists.

pub mod allocator;
pub mod atomic;
pub mod bag;
pub mod classes;
pub mod eval;
pub mod files;
pub mod frontend;
pub mod geometry;
pub mod grid;
pub mod ipm;
pub mod model;
pub mod osm;
pub mod params;
pub mod pipeline;
pub mod real;
pub mod ros;
pub mod sim;
pub mod train;
pub mod vectorize;
