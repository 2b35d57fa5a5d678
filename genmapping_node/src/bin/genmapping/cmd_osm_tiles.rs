//! `genmapping osm-tiles`: cut an extract into a slippy-map tile folder of OSM XML files.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;
use genmapping::osm::tiles::{
    DEFAULT_MAX_TILES, DEFAULT_ZOOM, MAX_ZOOM, cut_into_tiles, ways_to_osm_xml,
};
use genmapping::osm::{DEFAULT_HIGHWAYS, OsmMap, TileId};

/// Arguments of `genmapping osm-tiles`.
#[derive(Debug, Args)]
pub struct OsmTilesArgs {
    /// OSM extract, `.osm.pbf` or `.osm` XML.
    #[arg(long, value_name = "FILE")]
    map: PathBuf,
    /// Output folder; tiles are written as `<out>/<z>/<x>/<y>.osm`.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Zoom level.
    #[arg(long, default_value_t = DEFAULT_ZOOM)]
    z: u8,
    /// `highway` values kept, comma-separated [default: the 15 road classes of docs/DESIGN.md, BEV
    /// grid].
    #[arg(long, value_name = "LIST", value_delimiter = ',', value_parser = crate::bounds::highway)]
    highways: Option<Vec<String>>,
    /// Most tiles to write (a way spanning the world would otherwise make a billion).
    #[arg(long, default_value_t = DEFAULT_MAX_TILES as u64,
          value_parser = clap::value_parser!(u64).range(1..=DEFAULT_MAX_TILES as u64 * 40))]
    max_tiles: u64,
    /// Write into a non-empty --out, replacing tiles of the same name (otherwise refused).
    #[arg(long)]
    force: bool,
}

/// Writes `bytes` to `path` (creating its folder) by way of a temporary file and a rename.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    genmapping::atomic::write_atomic(path, bytes)
        .with_context(|| format!("writing {}", path.display()))
}

/// Runs `genmapping osm-tiles`.
pub fn run(args: OsmTilesArgs) -> Result<()> {
    anyhow::ensure!(args.z <= MAX_ZOOM, "--z {} is above {MAX_ZOOM}", args.z);
    // A --out that cannot be listed (a file, say) is left to the writes below to name.
    let non_empty = genmapping::files::dir_has_entries(&args.out).unwrap_or(false);
    anyhow::ensure!(
        args.force || !non_empty,
        "{} is not empty: pass --force to write the tiles into it (replacing tiles of the same \
         name)",
        args.out.display()
    );
    let highways = args
        .highways
        .unwrap_or_else(|| DEFAULT_HIGHWAYS.iter().map(|s| (*s).to_owned()).collect());
    let map = OsmMap::load(&args.map, &highways).context("loading the OSM map")?;
    let mut tiles = cut_into_tiles(map.ways(), args.z, args.max_tiles as usize)
        .with_context(|| format!("cutting {} (--max-tiles)", args.map.display()))?;
    // Tiles of the extract's area without roads are written too (empty), so a reader can tell
    // "no roads here" from "tile not there".
    let corners = map
        .ways()
        .iter()
        .flat_map(|w| &w.coords)
        .fold(None, |acc, c| {
            let t = TileId::containing(*c, args.z);
            Some(match acc {
                None => (t.x, t.x, t.y, t.y),
                Some((x0, x1, y0, y1)) => (t.x.min(x0), t.x.max(x1), t.y.min(y0), t.y.max(y1)),
            })
        });
    if let Some((x0, x1, y0, y1)) = corners {
        let area = (u64::from(x1 - x0) + 1) * (u64::from(y1 - y0) + 1);
        anyhow::ensure!(
            area <= args.max_tiles,
            "{}: the extract's bounding box spans {area} tiles at z = {}, more than \
             --max-tiles {}",
            args.map.display(),
            args.z,
            args.max_tiles
        );
        for x in x0..=x1 {
            for y in y0..=y1 {
                if let Some(t) = TileId::new(args.z, x, y) {
                    tiles.entry(t).or_default();
                }
            }
        }
    }
    for (tile, ways) in &tiles {
        let path = args
            .out
            .join(tile.z.to_string())
            .join(tile.x.to_string())
            .join(format!("{}.osm", tile.y));
        write_atomic(&path, &ways_to_osm_xml(ways))?;
    }
    println!(
        "osm-tiles: {} ways of {} cut into {} tiles at z = {} → {}",
        map.ways().len(),
        args.map.display(),
        tiles.len(),
        args.z,
        args.out.display()
    );
    Ok(())
}
