//! OpenStreetMap prior: extracts, spatial index, GPS → ego frame, rasterizing.
//!
//! Load an extract once ([`OsmPrior::load`] or [`OsmMap::load`]), or set up tile sources
//! ([`TileManager`]: extract, tile folder, cache, Overpass), then per GPS fix and heading ask
//! for the raster of drivable centrelines in the BEV grid ([`PriorSource::rasterize`]). The
//! data is © OpenStreetMap contributors, ODbL: whoever ships an extract ships its attribution.

mod extract;
pub mod geodesy;
mod map;
pub mod overpass;
mod raster;
mod source;
pub mod tile_cache;
mod tile_error;
pub mod tile_manager;
pub mod tiles;

use std::path::{Path, PathBuf};

use thiserror::Error;

pub use extract::{LoadStats, MapFormat, OsmWay};
pub use geodesy::LatLon;
pub use map::OsmMap;
pub use raster::{OsmRaster, ROAD};
pub use source::{Coverage, PriorRaster, PriorSource};
pub use tile_error::TileError;
pub use tile_manager::{
    SourceKind, SourceReport, TileManager, TileOrigin, TileSourceConfig, TileState, TileStatus,
    TileSummary, TiledRaster,
};
pub use tiles::{TileBbox, TileId};

use crate::grid::BevGrid;

/// The `highway` values drawn by default: the drivable road classes of docs/DESIGN.md, BEV grid.
pub const DEFAULT_HIGHWAYS: [&str; 15] = [
    "motorway",
    "trunk",
    "primary",
    "secondary",
    "tertiary",
    "unclassified",
    "residential",
    "living_street",
    "service",
    "road",
    "motorway_link",
    "trunk_link",
    "primary_link",
    "secondary_link",
    "tertiary_link",
];

/// Default stroke width of a centreline, in cells.
pub const DEFAULT_THICKNESS_CELLS: u32 = 5;

/// Why an extract could not be loaded or a raster not drawn.
#[derive(Debug, Error)]
pub enum OsmError {
    /// The file could not be opened or read.
    // The OS error is part of the message rather than a `source`, so `{:#}` chains in the
    // binary do not print it twice.
    #[error("cannot read OSM extract {}: {error}", path.display())]
    Io {
        /// The extract.
        path: PathBuf,
        /// What the OS said.
        error: std::io::Error,
    },
    /// The file is neither PBF nor XML, or empty.
    #[error("OSM extract {} has no recognisable format: {reason}", path.display())]
    Format {
        /// The extract.
        path: PathBuf,
        /// What was wrong.
        reason: String,
    },
    /// The file is corrupt or truncated PBF.
    #[error("OSM extract {} is not valid OSM PBF: {reason}", path.display())]
    Pbf {
        /// The extract.
        path: PathBuf,
        /// What was wrong.
        reason: String,
    },
    /// The file is malformed or truncated OSM XML.
    #[error("OSM extract {} is not valid OSM XML at byte {position}: {reason}", path.display())]
    Xml {
        /// The extract.
        path: PathBuf,
        /// Byte offset where the problem was found.
        position: u64,
        /// What was wrong.
        reason: String,
    },
    /// The fix or heading is not a usable number.
    #[error("GPS fix lat {lat}, lon {lon}, yaw {yaw} rad is not usable: {reason}")]
    BadFix {
        /// Latitude in degrees.
        lat: f64,
        /// Longitude in degrees.
        lon: f64,
        /// Heading in radians.
        yaw: f64,
        /// What was wrong.
        reason: &'static str,
    },
    /// The stroke width is outside 1..=1000 cells.
    #[error("OSM line thickness {0} cells is outside 1..=1000")]
    BadThickness(u32),
    /// The grid cannot hold a raster.
    #[error("grid of {cols}×{rows} cells cannot hold a raster")]
    BadGrid {
        /// Columns.
        cols: usize,
        /// Rows.
        rows: usize,
    },
}

/// Where `base_link` is: a WGS84 fix and the heading of its x axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EgoPose {
    /// Latitude in degrees (WGS84).
    pub lat_deg: f64,
    /// Longitude in degrees (WGS84).
    pub lon_deg: f64,
    /// Heading of `base_link` x in ENU, radians counter-clockwise from east (REP-103).
    pub yaw_rad: f64,
}

impl EgoPose {
    /// A pose from a fix in degrees and a heading in radians.
    pub const fn new(lat_deg: f64, lon_deg: f64, yaw_rad: f64) -> Self {
        Self {
            lat_deg,
            lon_deg,
            yaw_rad,
        }
    }

    /// Checks that the numbers describe a place and a heading.
    pub fn validate(&self) -> Result<(), OsmError> {
        let bad = |reason| OsmError::BadFix {
            lat: self.lat_deg,
            lon: self.lon_deg,
            yaw: self.yaw_rad,
            reason,
        };
        if !(self.lat_deg.is_finite() && self.lon_deg.is_finite() && self.yaw_rad.is_finite()) {
            return Err(bad("not finite"));
        }
        if self.lat_deg.abs() > 90.0 {
            return Err(bad("latitude outside [−90, 90]"));
        }
        Ok(())
    }
}

/// Settings of the OSM prior (merged into the node parameters by the node).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OsmPriorConfig {
    /// `highway` values kept as drivable.
    pub highways: Vec<String>,
    /// Stroke width of a centreline in cells.
    pub thickness_cells: u32,
}

impl Default for OsmPriorConfig {
    /// The values of docs/DESIGN.md, BEV grid: the 15 drivable classes, 5 cells thick.
    fn default() -> Self {
        Self {
            highways: DEFAULT_HIGHWAYS.iter().map(|s| (*s).to_owned()).collect(),
            thickness_cells: DEFAULT_THICKNESS_CELLS,
        }
    }
}

impl OsmMap {
    /// Draws the ways near `pose` into `grid`, `thickness_cells` wide, rotated into the heading.
    pub fn rasterize(
        &self,
        pose: &EgoPose,
        grid: &BevGrid,
        thickness_cells: u32,
    ) -> Result<OsmRaster, OsmError> {
        raster::rasterize(self, pose, grid, thickness_cells)
    }
}

/// A loaded map with its prior settings: the one object the pipeline keeps.
#[derive(Debug, Clone)]
pub struct OsmPrior {
    map: OsmMap,
    config: OsmPriorConfig,
}

impl OsmPrior {
    /// Loads the extract at `path` with the highway filter of `config`.
    pub fn load(path: impl AsRef<Path>, config: &OsmPriorConfig) -> Result<Self, OsmError> {
        if config.thickness_cells == 0 || config.thickness_cells > 1000 {
            return Err(OsmError::BadThickness(config.thickness_cells));
        }
        Ok(Self {
            map: OsmMap::load(path, &config.highways)?,
            config: config.clone(),
        })
    }

    /// A prior over an already built map.
    pub fn new(map: OsmMap, config: OsmPriorConfig) -> Self {
        Self { map, config }
    }

    /// The road map.
    pub fn map(&self) -> &OsmMap {
        &self.map
    }

    /// The settings.
    pub fn config(&self) -> &OsmPriorConfig {
        &self.config
    }

    /// The prior raster around `pose` in `grid`.
    pub fn rasterize(&self, pose: &EgoPose, grid: &BevGrid) -> Result<OsmRaster, OsmError> {
        self.map.rasterize(pose, grid, self.config.thickness_cells)
    }
}
