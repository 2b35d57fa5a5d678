//! `genmapping openlane`: one OpenLane segment (Waymo front camera + 3D lane annotations)
//! into a dataset (format version 2) and, optionally, a rosbag2 bag.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use genmapping::real::openlane;
use genmapping::real::writer::node_params_yaml;
use genmapping::sim::Dataset;

/// Arguments of `genmapping openlane`.
#[derive(Debug, Args)]
pub struct OpenlaneArgs {
    /// Image folder of the segment (`images/<segment>/` with `<stamp>.jpg`), or the folder
    /// that holds `<segment>/`.
    #[arg(long, value_name = "DIR")]
    images: PathBuf,
    /// Annotation folder of the segment (`lane3d/<segment>/` with `<stamp>.json`), or a folder
    /// holding exactly one segment folder.
    #[arg(long, value_name = "DIR")]
    lane3d: PathBuf,
    /// Output dataset folder (must not exist).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Also write a rosbag2 bag here (must not exist).
    #[arg(long, value_name = "BAGDIR")]
    bag: Option<PathBuf>,
}

/// Runs `genmapping openlane`.
pub fn run(args: OpenlaneArgs) -> Result<()> {
    let dataset = openlane::convert(&args.images, &args.lane3d, &args.out, args.bag.as_deref())
        .with_context(|| format!("converting OpenLane annotations {}", args.lane3d.display()))?;
    let ds =
        Dataset::open(&dataset).with_context(|| format!("reading back {}", dataset.display()))?;
    let scene = ds
        .manifest()
        .provenance
        .as_ref()
        .map(|p| p.scene.clone())
        .unwrap_or_default();
    println!("{} frames of {scene} into {}", ds.len(), dataset.display());
    println!(
        "  labelled: divider, boundary (OpenLane has no crossings); cells outside the camera's view of the annotated road are unlabelled"
    );
    if let Some(b) = &args.bag {
        println!("  bag: {}", b.display());
    }
    println!("node parameters for this rig (cameras on compressed topics):");
    print!("{}", node_params_yaml(&[openlane::CAMERA.to_string()]));
    Ok(())
}
