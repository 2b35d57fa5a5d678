//! `genmapping argoverse2`: one Argoverse 2 sensor log into a dataset (format version 2) and,
//! optionally, a rosbag2 bag.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use genmapping::real::argoverse2;
use genmapping::real::writer::node_params_yaml;
use indicatif::{ProgressBar, ProgressStyle};

/// Arguments of `genmapping argoverse2`.
#[derive(Debug, Args)]
pub struct Argoverse2Args {
    /// The log folder (named by its log id): holds `calibration/`, `map/`, `sensors/cameras/`
    /// and `city_SE3_egovehicle.feather`.
    #[arg(long, value_name = "DIR")]
    log: PathBuf,
    /// Output dataset folder (must not exist).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Also write a rosbag2 bag here (must not exist).
    #[arg(long, value_name = "BAGDIR")]
    bag: Option<PathBuf>,
    /// Time between frames, seconds (frames are taken at ring_front_center image stamps).
    #[arg(long, value_name = "S", default_value_t = argoverse2::DEFAULT_PERIOD_S)]
    period: f64,
}

/// Runs `genmapping argoverse2`.
pub fn run(args: Argoverse2Args) -> Result<()> {
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} argoverse2 [{bar:30}] {pos}/{len} frames, ETA {eta}",
        )
        .context("progress template")?
        .progress_chars("=> "),
    );
    let mut frames = 0;
    let dataset = argoverse2::convert(
        &args.log,
        &args.out,
        args.bag.as_deref(),
        args.period,
        |k, n| {
            frames = k;
            bar.set_length(n as u64);
            bar.set_position(k as u64);
        },
    )
    .with_context(|| format!("converting Argoverse 2 log {}", args.log.display()))?;
    bar.finish_and_clear();
    println!("{frames} frames into {}", dataset.display());
    if let Some(b) = &args.bag {
        println!("  bag: {}", b.display());
    }
    let cameras: Vec<String> = argoverse2::RING_CAMERAS
        .iter()
        .map(|c| c.to_string())
        .collect();
    println!("node parameters for this rig (cameras on compressed topics):");
    print!("{}", node_params_yaml(&cameras));
    Ok(())
}
