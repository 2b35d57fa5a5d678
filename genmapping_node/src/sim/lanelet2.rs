//! Worlds from Lanelet2 maps (OSM XML): lane lines, curbs and crossings become map elements,
//! lanelets the road surface, and the ego drives along a chain of successive lanelets.

use std::path::Path;

use super::{SimError, World};

/// Loads a Lanelet2 map as a world (not yet implemented).
pub fn load_world(path: &Path, _seed: u64) -> Result<World, SimError> {
    Err(SimError::Lanelet {
        path: path.to_path_buf(),
        reason: "not implemented yet".into(),
    })
}
