//! `genmapping render`: one dataset frame as a picture a person can check.
//!
//! Top: the camera images in rig order. Bottom, four bird's-eye panels drawn with the ego's
//! forward direction up and its left to the left (the grid turned, not the grid PNG layout):
//! the IPM image, the OSM prior around the GPS fix, the ground truth, and the ground truth over
//! the IPM image; and a fifth, the frame's drivable area tinted over the IPM image, where the
//! frame has one (simulated worlds, and nuScenes scenes whose boundary is the outline of the
//! semantic-prior raster, which takes in sidewalks in places: this is where to see it). The
//! ego's origin is marked in red.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use genmapping::ipm::{IpmLut, RgbView};
use genmapping::osm::{EgoPose, OsmPrior, OsmPriorConfig, OsmRaster};
use genmapping::sim::Dataset;
use image::{Rgb, RgbImage, imageops};

use crate::out::write_png;
use crate::render::bev_panel;
use genmapping::classes::class_color;

/// Arguments of `genmapping render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Dataset folder written by `genmapping sim`.
    dir: PathBuf,
    /// Frame number (position in the manifest).
    #[arg(long, default_value_t = 0)]
    frame: usize,
    /// Output PNG.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Replace the output if it exists (otherwise an existing one is refused).
    #[arg(long)]
    force: bool,
    /// Width of one camera tile, pixels (16–4096).
    #[arg(long, default_value_t = 400, value_parser = clap::value_parser!(u32).range(16..=4096))]
    tile: u32,
}

/// Runs `genmapping render`.
pub fn run(args: RenderArgs) -> Result<()> {
    crate::out::refuse_existing(&args.out, args.force)?;
    let ds = Dataset::open(&args.dir).with_context(|| format!("opening {}", args.dir.display()))?;
    let loaded = ds.load(args.frame)?;
    let (frame, rig) = (&loaded.frame, &loaded.rig);
    let grid = ds.grid()?;
    // Camera tiles, two rows.
    let n = frame.images.len().max(1);
    let per_row = n.div_ceil(2) as u32;
    let (tw, th) = (args.tile, args.tile * 3 / 4);
    let scale = 2;
    let bev_w = grid.rows as u32 * scale;
    let bev_h = grid.cols as u32 * scale;
    // IPM of the frame's images through the stored calibration.
    let lut = IpmLut::build(rig, &grid, 0.0);
    let views: Vec<Option<RgbView<'_>>> = frame
        .images
        .iter()
        .map(|im| {
            Some(RgbView {
                width: im.width,
                height: im.height,
                data: &im.rgb,
            })
        })
        .collect();
    let ipm = lut.apply_rgb(&views).context("IPM of the frame")?;
    let osm = osm_raster(&ds, frame, &grid)?;
    let panels = bev_panels(&grid, scale, &ipm, &osm, &frame.gt, &frame.drivable);
    let n_bev = panels.len() as u32;
    let width = (per_row * tw).max(n_bev * bev_w + n_bev.saturating_sub(1) * 10);
    let height = 2 * th + 10 + bev_h;
    let mut canvas = RgbImage::from_pixel(width, height, Rgb([30, 30, 30]));
    draw_cameras(&mut canvas, frame, per_row, (tw, th))?;
    for (i, p) in panels.iter().enumerate() {
        imageops::overlay(
            &mut canvas,
            p,
            (i as u32 * (bev_w + 10)) as i64,
            (2 * th + 10) as i64,
        );
    }
    write_png(
        &args.out,
        canvas.width() as usize,
        canvas.height() as usize,
        image::ExtendedColorType::Rgb8,
        canvas.as_raw(),
    )?;
    println!(
        "render: frame {} of {} ({} cameras, {} OSM road cells) → {}",
        frame.index,
        args.dir.display(),
        frame.images.len(),
        osm.road_cells(),
        args.out.display()
    );
    Ok(())
}

/// Draws the camera images into `canvas`, `per_row` tiles of `(tw, th)` pixels a row.
fn draw_cameras(
    canvas: &mut RgbImage,
    frame: &genmapping::sim::SimFrame,
    per_row: u32,
    (tw, th): (u32, u32),
) -> Result<()> {
    for (i, im) in frame.images.iter().enumerate() {
        let src = RgbImage::from_raw(im.width as u32, im.height as u32, im.rgb.clone())
            .with_context(|| format!("camera {} image size", im.name))?;
        let f = (tw as f64 / im.width as f64).min(th as f64 / im.height as f64);
        let (w, h) = (
            ((im.width as f64 * f) as u32).max(1),
            ((im.height as f64 * f) as u32).max(1),
        );
        let small = imageops::resize(&src, w, h, imageops::FilterType::Triangle);
        let (r, c) = (i as u32 / per_row, i as u32 % per_row);
        let x = c * tw + (tw - w) / 2;
        let y = r * th + (th - h) / 2;
        imageops::overlay(canvas, &small, x as i64, y as i64);
    }
    Ok(())
}

/// The dataset's OSM prior at the frame's GPS fix and true heading (empty without one).
fn osm_raster(
    ds: &Dataset,
    frame: &genmapping::sim::SimFrame,
    grid: &genmapping::grid::BevGrid,
) -> Result<OsmRaster> {
    Ok(match ds.osm_path() {
        Some(path) => {
            let prior = OsmPrior::load(&path, &OsmPriorConfig::default())
                .with_context(|| format!("loading {}", path.display()))?;
            let pose = EgoPose::new(frame.gps.lat, frame.gps.lon, frame.pose.yaw);
            prior
                .rasterize(&pose, grid)
                .context("rasterizing the OSM prior")?
        }
        None => OsmRaster::empty(*grid),
    })
}

/// Tint of drivable cells over the IPM image, and its weight.
const DRIVABLE_TINT: ([f32; 3], f32) = ([40.0, 110.0, 255.0], 0.45);

/// The bird's-eye panels: IPM, OSM prior, ground truth, ground truth over IPM, and where the
/// frame has a drivable area (`drivable` not empty), its drivable cells (1) tinted over IPM.
fn bev_panels(
    grid: &genmapping::grid::BevGrid,
    scale: u32,
    ipm: &genmapping::ipm::IpmImage,
    osm: &OsmRaster,
    gt: &[u8],
    drivable: &[u8],
) -> Vec<RgbImage> {
    let cols = grid.cols;
    let ipm_px = |r: usize, c: usize| {
        let i = (r * cols + c) * 3;
        [ipm.rgb[i], ipm.rgb[i + 1], ipm.rgb[i + 2]]
    };
    let mut panels = vec![
        bev_panel(grid, scale, ipm_px),
        bev_panel(grid, scale, |r, c| {
            let v = osm.data[r * cols + c];
            [v / 2, v, v / 2]
        }),
        bev_panel(grid, scale, |r, c| class_color(gt[r * cols + c])),
        bev_panel(grid, scale, |r, c| {
            let k = gt[r * cols + c];
            let p = ipm_px(r, c);
            if k == 0 {
                p
            } else {
                let q = class_color(k);
                [
                    ((p[0] as u16 + q[0] as u16) / 2) as u8,
                    ((p[1] as u16 + q[1] as u16) / 2) as u8,
                    ((p[2] as u16 + q[2] as u16) / 2) as u8,
                ]
            }
        }),
    ];
    if !drivable.is_empty() {
        let (tint, w) = DRIVABLE_TINT;
        panels.push(bev_panel(grid, scale, |r, c| {
            let p = ipm_px(r, c);
            if drivable.get(r * cols + c) == Some(&1) {
                std::array::from_fn(|k| ((1.0 - w) * f32::from(p[k]) + w * tint[k]).round() as u8)
            } else {
                p
            }
        }));
    }
    panels
}
