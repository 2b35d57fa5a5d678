//! The prior as the pipeline asks for it: one extract held in memory, or tiles from the
//! [`TileManager`] (which may lack some of the patch while they are fetched).

use std::sync::Arc;
use std::time::Duration;

use super::tile_error::TileError;
use super::tile_manager::TileManager;
use super::{EgoPose, OsmPrior, OsmRaster};
use crate::grid::BevGrid;

/// Where the prior of each frame comes from.
#[derive(Debug, Clone)]
pub enum PriorSource {
    /// A whole extract loaded at start (boxed: it is large beside the other variant).
    Map(Box<OsmPrior>),
    /// Tiles around the vehicle, read and fetched in the background.
    Tiles {
        /// The tile sources and their workers.
        manager: Arc<TileManager>,
        /// How long a frame may wait for the tiles of its patch: `None` for the live node (it
        /// never waits on a disk or the network), a bound for offline replay (every frame gets
        /// the prior a fast enough source would have given it).
        wait: Option<Duration>,
    },
}

impl From<OsmPrior> for PriorSource {
    fn from(p: OsmPrior) -> Self {
        PriorSource::Map(Box::new(p))
    }
}

/// How much of the patch around the fix the prior covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Coverage {
    /// Every tile (or the extract) answered for the whole patch.
    Complete,
    /// Some tiles of the patch were not present.
    Partial {
        /// Tiles of the patch not present.
        missing_tiles: usize,
        /// Tiles the patch touches.
        tiles: usize,
    },
}

/// The prior raster of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PriorRaster {
    /// Road cells of what was present.
    pub raster: OsmRaster,
    /// Whether that was the whole patch.
    pub coverage: Coverage,
    /// Per cell, whether it lies in a tile that was not present (`None` when complete).
    pub unknown: Option<Vec<bool>>,
}

impl PriorSource {
    /// The prior around `pose` on `grid`: with tiles, prefetch follows the pose first.
    pub fn rasterize(&self, pose: &EgoPose, grid: &BevGrid) -> Result<PriorRaster, TileError> {
        match self {
            PriorSource::Map(p) => Ok(PriorRaster {
                raster: p.rasterize(pose, grid).map_err(TileError::Raster)?,
                coverage: Coverage::Complete,
                unknown: None,
            }),
            PriorSource::Tiles { manager, wait } => {
                manager.update_fix(pose, grid);
                if let Some(limit) = wait {
                    manager.wait_for_patch(pose, grid, *limit);
                }
                let t = manager.rasterize(pose, grid)?;
                let coverage = if t.partial {
                    Coverage::Partial {
                        missing_tiles: t.missing.len(),
                        tiles: t.tiles.len(),
                    }
                } else {
                    Coverage::Complete
                };
                Ok(PriorRaster {
                    raster: t.raster,
                    coverage,
                    unknown: t.unknown,
                })
            }
        }
    }

    /// The tile manager, when the prior comes from tiles.
    pub fn tiles(&self) -> Option<&Arc<TileManager>> {
        match self {
            PriorSource::Map(_) => None,
            PriorSource::Tiles { manager, .. } => Some(manager),
        }
    }
}
