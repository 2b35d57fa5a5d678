//! `genmapping osm`: the OSM prior raster around a fix, as a PNG.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use genmapping::osm::{EgoPose, OsmPrior, OsmPriorConfig};

use crate::GridArgs;
use crate::out::write_png;

/// Arguments of `genmapping osm`.
#[derive(Debug, Args)]
pub struct OsmArgs {
    /// OSM extract, `.osm.pbf` or `.osm` XML.
    #[arg(long, value_name = "FILE")]
    map: PathBuf,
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
    /// Centreline width in cells.
    #[arg(long, default_value_t = genmapping::osm::DEFAULT_THICKNESS_CELLS)]
    thickness: u32,
    /// Drivable `highway` values, comma-separated [default: the 15 road classes of DESIGN.md].
    #[arg(long, value_name = "LIST", value_delimiter = ',')]
    highways: Option<Vec<String>>,
    #[command(flatten)]
    grid: GridArgs,
}

/// Runs `genmapping osm`.
pub fn run(args: OsmArgs) -> Result<()> {
    let grid = args.grid.grid()?;
    let mut config = OsmPriorConfig {
        thickness_cells: args.thickness,
        ..OsmPriorConfig::default()
    };
    if let Some(h) = args.highways {
        config.highways = h;
    }
    // The library error already names the file.
    let prior = OsmPrior::load(&args.map, &config).context("loading the OSM map")?;
    let pose = EgoPose::new(args.lat, args.lon, args.yaw_deg.to_radians());
    let raster = prior
        .rasterize(&pose, &grid)
        .with_context(|| format!("rasterizing {} around the fix", args.map.display()))?;
    write_png(
        &args.out,
        grid.cols,
        grid.rows,
        image::ExtendedColorType::L8,
        &raster.data,
    )?;
    println!(
        "osm: {} ways near ({}, {}) yaw {}°, {} road cells of {}×{} → {}",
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
