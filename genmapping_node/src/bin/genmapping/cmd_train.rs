//! `genmapping train`: trains the network on `genmapping sim` datasets.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use genmapping::eval::score_cell;
use genmapping::train::{TrainOptions, sidecar, train};
use indicatif::{ProgressBar, ProgressStyle};

/// Arguments of `genmapping train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Dataset folders written by `genmapping sim`, comma-separated (one rig).
    #[arg(long, value_delimiter = ',', required = true)]
    data: Vec<PathBuf>,
    /// Datasets to validate on, comma-separated; default: every 10th training frame held out.
    #[arg(long, value_delimiter = ',')]
    val_data: Vec<PathBuf>,
    /// Network configuration: `lite`, `paper` or a YAML file.
    #[arg(long, default_value = "lite")]
    config: String,
    /// Epochs (a resumed run continues up to this count).
    #[arg(long, default_value_t = 1)]
    epochs: usize,
    /// Samples per step.
    #[arg(long, default_value_t = 1)]
    batch: usize,
    /// Weights file written every epoch; `.csv`, `.state.json` and `.optim.bpk` go beside it.
    #[arg(long)]
    out: PathBuf,
    /// Replace an existing --out and its log (`--resume W --out W` continues W without it).
    #[arg(long)]
    force: bool,
    /// Continue from a checkpoint written by an earlier run (its weights file).
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Train without the OSM prior.
    #[arg(long)]
    no_osm: bool,
    /// Photometric augmentation per camera image: exposure, contrast, gamma, colour, blur,
    /// motion blur, sensor noise, JPEG re-encoding.
    #[arg(long)]
    photometric: bool,
    /// Probability of training a sample without its OSM prior, so that the weights map well
    /// with no extract at hand.
    #[arg(long, default_value_t = 0.0, value_parser = parse_probability)]
    osm_dropout: f64,
    /// Start from these weights (fine-tuning) with a fresh schedule and optimizer.
    #[arg(long, conflicts_with = "resume")]
    init: Option<PathBuf>,
    /// Turn off Bidirectional Data Augmentation's forward rotation/flip.
    #[arg(long)]
    no_augment: bool,
    /// CVML weight α3 (0 turns Cross-View Map Learning off).
    #[arg(long, default_value_t = 0.1)]
    cvml_weight: f32,
    /// Initial learning rate.
    #[arg(long, default_value_t = 2.5e-4)]
    lr: f64,
    /// Final learning rate of the cosine schedule.
    #[arg(long, default_value_t = 1e-5)]
    min_lr: f64,
    /// Seed of initial weights, shuffles and augmentation.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Data-loader threads.
    #[arg(long, default_value_t = 1)]
    loader_threads: usize,
    /// Stop each epoch after this many steps.
    #[arg(long)]
    steps_per_epoch: Option<usize>,
    /// Stop after this epoch; the learning-rate schedule still spans --epochs, and --resume
    /// goes on from there.
    #[arg(long)]
    stop_after: Option<usize>,
}

/// Parses a probability in [0, 1].
fn parse_probability(s: &str) -> Result<f64, String> {
    let p: f64 = s.parse().map_err(|e| format!("`{s}`: {e}"))?;
    if (0.0..=1.0).contains(&p) {
        Ok(p)
    } else {
        Err(format!("`{s}` is not a probability in [0, 1]"))
    }
}

/// Runs `genmapping train`.
pub fn run(args: TrainArgs) -> Result<()> {
    // Continuing a run into its own weights is what --resume is for; anything else that
    // would replace weights or their log needs --force.
    if args.resume.as_deref() != Some(args.out.as_path()) {
        crate::out::refuse_existing(&args.out, args.force)?;
        crate::out::refuse_existing(&genmapping::train::sidecar(&args.out, ".csv"), args.force)?;
    }
    let mut opts = TrainOptions::new(args.data.clone(), args.out.clone());
    opts.val_data = args.val_data;
    opts.config = args.config;
    opts.epochs = args.epochs;
    opts.batch = args.batch;
    opts.resume = args.resume;
    opts.no_osm = args.no_osm;
    opts.augment = !args.no_augment;
    opts.photometric = args.photometric;
    opts.osm_dropout = args.osm_dropout;
    opts.init = args.init;
    opts.loss.alpha[2] = args.cvml_weight;
    opts.lr = args.lr;
    opts.min_lr = args.min_lr;
    opts.seed = args.seed;
    opts.loader_threads = args.loader_threads;
    opts.steps_per_epoch = args.steps_per_epoch;
    opts.stop_after = args.stop_after;
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} epoch {prefix} [{bar:30}] {pos}/{len} steps, {msg}, ETA {eta}",
        )
        .context("progress template")?
        .progress_chars("=> "),
    );
    let report = train(
        &opts,
        |s| {
            if bar.length() != Some(s.total_steps as u64) {
                bar.set_length(s.total_steps as u64);
            }
            bar.set_position(s.step as u64);
            bar.set_prefix(s.epoch.to_string());
            bar.set_message(format!(
                "loss {:.4} (bev {:.4}, pv {:.4}, cvml {:.4}), lr {:.2e}",
                s.loss, s.loss_bev, s.loss_pv, s.loss_cvml, s.lr
            ));
        },
        |row| {
            let [d, p, b] = row.val_iou.map(|v| score_cell(v, 4));
            bar.println(format!(
                "epoch {}: loss {:.4}, val mIoU {:.4} (divider {d}, ped_crossing {p}, boundary {b}), {:.0} s",
                row.epoch, row.loss, row.val_miou, row.seconds
            ));
        },
    )
    .with_context(|| format!("training into {}", args.out.display()))?;
    bar.finish_and_clear();
    if report.validated_on_training_frames {
        println!(
            "note: only {} frames, so validation used the training frames",
            report.split.0
        );
    }
    if let Some(last) = report.log.last() {
        println!(
            "trained {} epochs on {} frames (validated on {}): loss {:.4}, val mIoU {:.4}",
            last.epoch, report.split.0, report.split.1, last.loss, last.val_miou
        );
    }
    println!(
        "weights {} (log {})",
        args.out.display(),
        sidecar(&args.out, ".csv").display()
    );
    Ok(())
}
