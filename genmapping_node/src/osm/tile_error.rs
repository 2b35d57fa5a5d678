//! Why a tile could not be had: the error of the tile manager and of every tile source.

use std::path::PathBuf;

use thiserror::Error;

use super::OsmError;
use super::tiles::TileId;

/// Why a tile could not be had, or the manager not set up.
#[derive(Debug, Error)]
pub enum TileError {
    /// A file or folder could not be read or written.
    #[error("tile file {}: {error}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the OS said.
        error: std::io::Error,
    },
    /// The Overpass URL is not acceptable.
    #[error("Overpass URL {url}: {reason}")]
    BadUrl {
        /// The URL.
        url: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The request failed: transport, timeout, HTTP status, or an Overpass runtime error.
    #[error("tile {tile} from {url}: {reason}")]
    Http {
        /// The tile.
        tile: TileId,
        /// The endpoint.
        url: String,
        /// What happened.
        reason: String,
    },
    /// The response was larger than allowed.
    #[error("tile {tile} from {url}: response larger than {limit} bytes")]
    TooLarge {
        /// The tile.
        tile: TileId,
        /// The endpoint.
        url: String,
        /// The limit in bytes.
        limit: u64,
    },
    /// The data is not OSM (HTML, truncated XML, another XML document…).
    #[error("tile {tile} from {origin} is not usable OSM data: {source}")]
    Parse {
        /// The tile.
        tile: TileId,
        /// URL or file it came from.
        origin: String,
        /// The reader's complaint.
        source: Box<OsmError>,
    },
    /// The local extract could not be loaded.
    #[error("tile source: {0}")]
    Extract(#[source] OsmError),
    /// The settings are unusable.
    #[error("tile source settings: {0}")]
    BadConfig(String),
    /// Drawing the raster failed (bad pose or thickness).
    #[error("rasterizing from tiles: {0}")]
    Raster(#[source] OsmError),
}
