//! `genmapping osm`: the OSM prior raster around a fix, as a PNG.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Args;
use genmapping::osm::overpass::OverpassConfig;
use genmapping::osm::{
    EgoPose, OsmPrior, OsmPriorConfig, OsmRaster, TileManager, TileSourceConfig, TileState,
};

use crate::GridArgs;
use crate::out::write_png;

/// Arguments of `genmapping osm`.
#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("source").required(true).multiple(true).args(["map", "tiles", "online"])))]
pub struct OsmArgs {
    /// OSM extract, `.osm.pbf` or `.osm` XML.
    #[arg(long, value_name = "FILE")]
    map: Option<PathBuf>,
    /// Tile folder (`<dir>/<z>/<x>/<y>.osm` or `.osm.pbf`), e.g. made by `genmapping osm-tiles`.
    #[arg(long, value_name = "DIR")]
    tiles: Option<PathBuf>,
    /// Overpass API endpoint to fetch missing tiles from (https; http only on loopback
    /// unless --allow-http). Data © OpenStreetMap contributors, ODbL.
    #[arg(long, value_name = "URL")]
    online: Option<String>,
    /// Allow plain http to a non-loopback --online host (a depot server on a trusted network).
    #[arg(long)]
    allow_http: bool,
    /// Tile cache folder [default: $XDG_CACHE_HOME/genmapping or ~/.cache/genmapping].
    #[arg(long, value_name = "DIR")]
    cache: Option<PathBuf>,
    /// Seconds to wait for the tiles of the patch (and the limit of one HTTP request).
    #[arg(long, value_name = "S", default_value_t = 60.0, value_parser = crate::bounds::timeout)]
    timeout: f64,
    /// Zoom level of the tiles.
    #[arg(long, default_value_t = genmapping::osm::tiles::DEFAULT_ZOOM)]
    z: u8,
    /// Latitude of the fix, degrees (WGS84).
    #[arg(long, allow_negative_numbers = true)]
    lat: f64,
    /// Longitude of the fix, degrees (WGS84).
    #[arg(long, allow_negative_numbers = true)]
    lon: f64,
    /// Heading of base_link x, degrees counter-clockwise from east (REP-103: 90 = north).
    #[arg(long, allow_negative_numbers = true)]
    yaw_deg: f64,
    /// Output PNG: grayscale, cols wide × rows tall, row 0 at y_min (unflipped), 255 = road.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Replace the output if it exists (otherwise an existing one is refused).
    #[arg(long)]
    force: bool,
    /// Centreline width in cells.
    #[arg(long, default_value_t = genmapping::osm::DEFAULT_THICKNESS_CELLS)]
    thickness: u32,
    /// Drivable `highway` values, comma-separated [default: the 15 road classes of docs/DESIGN.md,
    /// BEV grid].
    #[arg(long, value_name = "LIST", value_delimiter = ',', value_parser = crate::bounds::highway)]
    highways: Option<Vec<String>>,
    #[command(flatten)]
    grid: GridArgs,
}

/// Runs `genmapping osm`.
pub fn run(args: OsmArgs) -> Result<()> {
    crate::out::refuse_existing(&args.out, args.force)?;
    let grid = args.grid.grid()?;
    let mut config = OsmPriorConfig {
        thickness_cells: args.thickness,
        ..OsmPriorConfig::default()
    };
    if let Some(h) = args.highways.clone() {
        config.highways = h;
    }
    let pose = EgoPose::new(args.lat, args.lon, args.yaw_deg.to_radians());
    let (raster, what) = match (&args.map, &args.tiles, &args.online) {
        (Some(map), None, None) => {
            // The library error already names the file.
            let prior = OsmPrior::load(map, &config).context("loading the OSM map")?;
            let raster = prior
                .rasterize(&pose, &grid)
                .with_context(|| format!("rasterizing {} around the fix", map.display()))?;
            (raster, map.display().to_string())
        }
        _ => from_tiles(&args, config, &pose, &grid)?,
    };
    write_png(
        &args.out,
        grid.cols,
        grid.rows,
        image::ExtendedColorType::L8,
        &raster.data,
    )?;
    println!(
        "osm: {} ways near ({}, {}) yaw {}°, {} road cells of {}×{} from {what} → {}",
        raster.ways_near,
        args.lat,
        args.lon,
        args.yaw_deg,
        raster.road_cells(),
        grid.cols,
        grid.rows,
        args.out.display()
    );
    Ok(())
}

/// The raster from tile sources: as a one-shot tool, wait (up to the timeout) for the patch.
fn from_tiles(
    args: &OsmArgs,
    config: OsmPriorConfig,
    pose: &EgoPose,
    grid: &genmapping::grid::BevGrid,
) -> Result<(OsmRaster, String)> {
    let timeout = Duration::from_secs_f64(args.timeout);
    let online = args.online.as_ref().map(|url| OverpassConfig {
        timeout,
        allow_plain_http: args.allow_http,
        ..OverpassConfig::new(url.clone())
    });
    let sources = TileSourceConfig {
        zoom: args.z,
        extract: args.map.clone(),
        tile_dir: args.tiles.clone(),
        cache_dir: args.cache.clone(),
        online,
        // A one-shot raster needs its own patch only.
        lookahead_m: 0.0,
        ..TileSourceConfig::default()
    };
    let manager = TileManager::new(sources, config).context("setting up the tile sources")?;
    let tiles = manager.patch_tiles(pose, grid);
    if !manager.wait_for(&tiles, timeout) {
        tracing::warn!("timed out waiting for tiles");
    }
    let result = manager
        .rasterize(pose, grid)
        .context("rasterizing from tiles around the fix")?;
    if result.partial {
        let why: Vec<String> = result
            .missing
            .iter()
            .map(|s| {
                let state = match s.state {
                    TileState::Pending => "still pending (timeout)",
                    TileState::Failed => "failed",
                    TileState::Missing => "missing",
                    TileState::Present => "present",
                };
                format!(
                    "tile {} {state}: {}",
                    s.tile,
                    s.last_error.as_deref().unwrap_or("-")
                )
            })
            .collect();
        anyhow::bail!(
            "the patch around the fix is incomplete:\n  {}",
            why.join("\n  ")
        );
    }
    let what = format!("{} tile(s)", result.tiles.len());
    Ok((result.raster, what))
}
