//! GenMapping: online HD maps from surround cameras through live Inverse Perspective Mapping
//! and an OpenStreetMap prior.
//!
//! Plain Rust over plain data; only `ros/` imports ros2-client and only `model/` and `train/`
//! import Burn. The design, the module map and the conventions are in `docs/DESIGN.md`.

#![warn(missing_docs)]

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
