//! `genmapping ipm`: camera images → the BEV IPM image, as a PNG.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use genmapping::geometry::Rig;
use genmapping::ipm::{IpmLut, RgbView};

use crate::GridArgs;
use crate::out::write_png;

/// Arguments of `genmapping ipm`.
#[derive(Debug, Args)]
pub struct IpmArgs {
    /// Rig file with the cameras' intrinsics and poses (format in params/README.md).
    #[arg(long)]
    rig: PathBuf,
    /// A camera image as NAME=PATH, NAME a camera `name` of the rig (case-insensitive); repeat
    /// for every camera you have. Any size: intrinsics are scaled to it. PNG or JPEG.
    #[arg(long = "image", value_name = "NAME=PATH", required = true)]
    images: Vec<String>,
    /// Output PNG: the RGB IPM image, one pixel per cell (row r at y_min + (r + 0.5)·res).
    #[arg(long)]
    out: PathBuf,
    /// Optional PNG: 255 where at least one camera sees the cell, 0 elsewhere.
    #[arg(long)]
    mask_out: Option<PathBuf>,
    /// Replace --out and --mask-out if they exist (otherwise an existing one is refused).
    #[arg(long)]
    force: bool,
    /// Height of the road plane in base_link, metres.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    plane_height: f64,
    #[command(flatten)]
    grid: GridArgs,
}

/// Runs `genmapping ipm`.
pub fn run(args: IpmArgs) -> Result<()> {
    crate::out::refuse_existing(&args.out, args.force)?;
    if let Some(m) = &args.mask_out {
        crate::out::refuse_existing(m, args.force)?;
    }
    let grid = args.grid.grid()?;
    let rig = Rig::load(&args.rig)?;
    if !args.plane_height.is_finite() {
        bail!("--plane-height {} is not finite", args.plane_height);
    }
    let mut images: Vec<Option<image::RgbImage>> = vec![None; rig.cameras.len()];
    for spec in &args.images {
        let Some((name, path)) = spec.split_once('=') else {
            bail!("--image {spec:?}: expected NAME=PATH");
        };
        let Some(index) = rig
            .cameras
            .iter()
            .position(|c| c.model.name.eq_ignore_ascii_case(name))
        else {
            let names: Vec<_> = rig.cameras.iter().map(|c| c.model.name.as_str()).collect();
            bail!(
                "--image {spec:?}: the rig {} has no camera {name:?} (it has {})",
                args.rig.display(),
                names.join(", ")
            );
        };
        if images[index].is_some() {
            bail!("--image {spec:?}: camera {name} given twice");
        }
        let img = image::open(path)
            .with_context(|| format!("reading the image of {name} from {path}"))?
            .to_rgb8();
        images[index] = Some(img);
    }
    // Cameras without an image keep their native size; they contribute nothing.
    let sizes: Vec<_> = rig
        .cameras
        .iter()
        .zip(&images)
        .map(|(c, img)| match img {
            Some(i) => (i.width(), i.height()),
            None => (c.model.width, c.model.height),
        })
        .collect();
    let rig = rig.resized(&sizes)?;
    let lut = IpmLut::build(&rig, &grid, args.plane_height);
    let views: Vec<_> = images
        .iter()
        .map(|img| {
            img.as_ref().map(|i| RgbView {
                width: i.width() as usize,
                height: i.height() as usize,
                data: i.as_raw(),
            })
        })
        .collect();
    let ipm = lut.apply_rgb(&views)?;
    write_png(
        &args.out,
        grid.cols,
        grid.rows,
        image::ExtendedColorType::Rgb8,
        &ipm.rgb,
    )?;
    if let Some(mask_out) = &args.mask_out {
        write_png(
            mask_out,
            grid.cols,
            grid.rows,
            image::ExtendedColorType::L8,
            &ipm.mask,
        )?;
    }
    let seen = ipm.mask.iter().filter(|&&m| m > 0).count();
    println!(
        "{}: {}×{} cells, {} of {} cameras given, {:.1} % of cells seen",
        args.out.display(),
        grid.cols,
        grid.rows,
        images.iter().filter(|i| i.is_some()).count(),
        rig.cameras.len(),
        100.0 * seen as f64 / grid.len() as f64
    );
    Ok(())
}
