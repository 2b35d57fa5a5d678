//! `genmapping osm`: the OSM prior raster around a fix, as a PNG.

use anyhow::Result;
use clap::Args;

use crate::GridArgs;

/// Arguments of `genmapping osm`.
#[derive(Debug, Args)]
pub struct OsmArgs {
    #[command(flatten)]
    grid: GridArgs,
}

/// Runs `genmapping osm`.
pub fn run(args: OsmArgs) -> Result<()> {
    let _ = args.grid.grid()?;
    anyhow::bail!("not implemented yet")
}
