//! `genmapping model`: the network's architecture, parameter counts and a timed forward pass.

use std::path::Path;

use anyhow::{Context, Result};
use clap::Args;
use genmapping::eval::Latency;
use genmapping::geometry::Rig;
use genmapping::ipm::RgbView;
use genmapping::model::{MapModel, NetworkConfig};

/// Arguments of `genmapping model`.
#[derive(Debug, Args)]
pub struct ModelArgs {
    /// Network configuration: `lite`, `paper` or a YAML file.
    #[arg(long, default_value = "lite")]
    config: String,
    /// Rig whose cameras feed the timed pass.
    #[arg(long, default_value = "params/rigs/nuscenes.yaml")]
    rig: std::path::PathBuf,
    /// Timed forward passes (after one warm-up).
    #[arg(long, default_value_t = 5)]
    runs: usize,
    /// Print the whole module tree.
    #[arg(long)]
    verbose: bool,
}

/// Runs `genmapping model`.
pub fn run(args: ModelArgs) -> Result<()> {
    let cfg = NetworkConfig::named(&args.config)?;
    println!(
        "{}",
        serde_yaml::to_string(&cfg).context("printing the config")?
    );
    let baseline = cfg.mlp_view.is_some();
    let mut model = MapModel::untrained(cfg);
    if args.verbose {
        println!("{}", model.describe());
    }
    let counts = model.param_counts();
    println!("parameters:");
    println!("  principal (VM-UNet)      {:>10}", counts.principal);
    // The baseline's perspective branch ends in its view MLP, GenMapping's in `L_d`.
    let tail = if baseline { "MLP" } else { "L_d" };
    println!("  perspective (ERFNet, {tail}) {:>9}", counts.perspective);
    println!("  prior (OSM)              {:>10}", counts.prior);
    println!("  total                    {:>10}", counts.total());
    let rig = Rig::load(Path::new(&args.rig))
        .with_context(|| format!("loading rig {}", args.rig.display()))?;
    let images: Vec<Vec<u8>> = rig
        .cameras
        .iter()
        .map(|c| {
            (0..c.model.width as usize * c.model.height as usize * 3)
                .map(|i| (i * 31 % 251) as u8)
                .collect()
        })
        .collect();
    let views: Vec<_> = rig
        .cameras
        .iter()
        .zip(&images)
        .map(|(c, d)| {
            Some(RgbView {
                width: c.model.width as usize,
                height: c.model.height as usize,
                data: d,
            })
        })
        .collect();
    let _ = model.predict(&rig, &views, None)?;
    let mut fwd = Vec::with_capacity(args.runs);
    let mut prep = Vec::with_capacity(args.runs);
    for _ in 0..args.runs {
        let p = model.predict(&rig, &views, None)?;
        fwd.push(p.forward_ms);
        prep.push(p.prepare_ms);
    }
    let (fwd, prep) = (Latency::of(&fwd), Latency::of(&prep));
    println!(
        "forward pass, {} cameras of {} ({} runs): median {:.1} ms, p95 {:.1} ms network + median {:.1} ms input preparation",
        rig.cameras.len(),
        rig.name,
        args.runs,
        fwd.median_ms,
        fwd.p95_ms,
        prep.median_ms
    );
    Ok(())
}
