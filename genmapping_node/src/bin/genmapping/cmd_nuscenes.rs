//! `genmapping nuscenes`: nuScenes scenes into datasets (format version 2) and rosbag2 bags.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use genmapping::real::nuscenes;
use genmapping::real::writer::NODE_PARAMS_FILE;
use indicatif::{ProgressBar, ProgressStyle};

/// Arguments of `genmapping nuscenes`.
#[derive(Debug, Args)]
pub struct NuscenesArgs {
    /// The nuScenes data root: holds `<version>/*.json`, `samples/` and `maps/`.
    #[arg(long)]
    dataroot: PathBuf,
    /// Table version: the folder under the data root (`v1.0-trainval`, `v1.0-mini`, …).
    #[arg(long, default_value = "v1.0-trainval")]
    version: String,
    /// Scene to convert (repeatable); default: every scene in the tables.
    #[arg(long = "scene", value_name = "NAME")]
    scenes: Vec<String>,
    /// Output dataset folder (must not exist); with several scenes, one folder per scene in it.
    #[arg(long)]
    out: PathBuf,
    /// Also write a rosbag2 bag here (must not exist); with several scenes, `BAG/<scene>/`.
    #[arg(long)]
    bag: Option<PathBuf>,
}

/// Runs `genmapping nuscenes`.
pub fn run(args: NuscenesArgs) -> Result<()> {
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("{spinner} {prefix} [{bar:30}] {pos}/{len} frames, ETA {eta}")
            .context("progress template")?
            .progress_chars("=> "),
    );
    let done = nuscenes::convert(
        &args.dataroot,
        &args.version,
        &args.scenes,
        &args.out,
        args.bag.as_deref(),
        |scene, k, n| {
            bar.set_prefix(scene.to_string());
            bar.set_length(n as u64);
            bar.set_position(k as u64);
        },
    )
    .with_context(|| {
        format!(
            "converting nuScenes {} of {}",
            args.version,
            args.dataroot.display()
        )
    })?;
    bar.finish_and_clear();
    for s in &done {
        println!(
            "{}: {} frames into {} (ground truth: {})",
            s.name,
            s.frames,
            s.dataset.display(),
            s.truth
        );
        if let Some(b) = &s.bag {
            println!("  bag: {}", b.display());
        }
    }
    if let Some(first) = done.first() {
        let params = first.dataset.join(NODE_PARAMS_FILE);
        println!(
            "the node reads these bags with `--params {}` (cameras on compressed topics):",
            params.display()
        );
        print!(
            "{}",
            std::fs::read_to_string(&params)
                .with_context(|| format!("reading {}", params.display()))?
        );
    }
    Ok(())
}
