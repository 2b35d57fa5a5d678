//! Fuzz targets for every parser of GenMapping's inputs; the bodies are in `targets.rs`,
//! shared with the stable corpus replay test.

pub mod targets;
