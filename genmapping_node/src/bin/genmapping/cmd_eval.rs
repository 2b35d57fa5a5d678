//! `genmapping eval`: IoU, mIoU, vector AP and speed of a model on a simulated dataset, and the
//! generalization ratio between two datasets.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use genmapping::eval::{EvalOptions, EvalReport, evaluate, score_cell};
use genmapping::model::MapModel;
use genmapping::pipeline::{Pipeline, PipelineConfig};
use genmapping::sim::Corruption;
use indicatif::{ProgressBar, ProgressStyle};

/// Arguments of `genmapping eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Dataset folder (`genmapping sim`, `genmapping nuscenes`, `genmapping argoverse2`).
    #[arg(long)]
    data: PathBuf,
    /// Weights file; default: the weights built into this binary.
    #[arg(long)]
    weights: Option<PathBuf>,
    /// Network configuration: `lite`, `paper` or a YAML file.
    #[arg(long, default_value = "lite")]
    config: String,
    /// Write the result as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Replace the --json file if it exists (otherwise an existing one is refused).
    #[arg(long)]
    force: bool,
    /// Evaluate with an empty OSM prior.
    #[arg(long)]
    no_osm: bool,
    /// Corrupt the images on the fly, NAME:LEVEL (e.g. fog:hard).
    #[arg(long)]
    corruption: Option<String>,
    /// Print the generalization ratio M_A→B / M_A with --train-data as A and --data as B.
    #[arg(long, requires = "train_data")]
    ratio: bool,
    /// Dataset A of the ratio (the kind of data the model was trained on).
    #[arg(long)]
    train_data: Option<PathBuf>,
    /// Evaluate at most this many frames of each dataset.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    max_frames: Option<u64>,
    /// Evaluate only frames START..END (indices, END excluded), e.g. `0..20`.
    #[arg(long, value_parser = parse_range)]
    frames: Option<std::ops::Range<usize>>,
}

/// Parses `START..END` with START ≤ END.
fn parse_range(s: &str) -> Result<std::ops::Range<usize>, String> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| format!("`{s}` is not START..END"))?;
    let parse = |t: &str| {
        t.trim()
            .parse::<usize>()
            .map_err(|e| format!("`{t}` in `{s}`: {e}"))
    };
    let (a, b) = (parse(a)?, parse(b)?);
    if a > b {
        return Err(format!("`{s}`: START is after END"));
    }
    Ok(a..b)
}

/// A fraction with four decimals, or `n/a` (a class the ground truth does not label).
fn cell(v: f64) -> String {
    score_cell(v, 4)
}

fn print(name: &str, r: &EvalReport) {
    let [i0, i1, i2] = r.iou.iou.map(cell);
    let [a0, a1, a2] = r.ap.class_ap.map(cell);
    println!(
        "{name}: mIoU {} (divider {i0}, ped_crossing {i1}, boundary {i2}); mAP {} (divider {a0}, ped_crossing {a1}, boundary {a2}); {} frames, {:.2} fps",
        cell(r.iou.miou),
        cell(r.ap.map),
        r.frames,
        r.fps
    );
    if let Some(d) = r.drivable_iou() {
        println!("{name}: drivable area IoU {}", cell(d));
    }
}

/// Runs `genmapping eval`.
pub fn run(args: EvalArgs) -> Result<()> {
    // Before the model loads and the frames run: a run that cannot write its figures is
    // refused at once.
    if let Some(j) = &args.json {
        crate::out::refuse_existing(j, args.force)?;
    }
    let model = MapModel::load(&args.config, args.weights.as_deref())?;
    let mut model = Pipeline::with_model(Box::new(model), PipelineConfig::default());
    let corruption = args
        .corruption
        .as_deref()
        .map(|c| c.parse::<Corruption>())
        .transpose()
        .context("--corruption")?;
    let opts = EvalOptions {
        no_osm: args.no_osm,
        corruption,
        max_frames: args.max_frames.map(|n| n as usize),
        frames: args.frames.clone(),
    };
    let run_one = |model: &mut Pipeline, data: &PathBuf| -> Result<EvalReport> {
        let bar = ProgressBar::new(0);
        bar.set_style(
            ProgressStyle::with_template(
                "{spinner} eval {prefix} [{bar:30}] {pos}/{len} frames, ETA {eta}",
            )
            .context("progress template")?
            .progress_chars("=> "),
        );
        bar.set_prefix(data.display().to_string());
        let r = evaluate(model, data, &opts, |k, n| {
            bar.set_length(n as u64);
            bar.set_position(k as u64);
        })
        .with_context(|| format!("evaluating on {}", data.display()))?;
        bar.finish_and_clear();
        Ok(r)
    };
    if args.ratio {
        let a_dir = args
            .train_data
            .as_ref()
            .context("--ratio needs --train-data")?;
        let a = run_one(&mut model, a_dir)?;
        let b = run_one(&mut model, &args.data)?;
        print(&format!("A {}", a_dir.display()), &a);
        print(&format!("B {}", args.data.display()), &b);
        let ratio = b.iou.miou / a.iou.miou;
        println!("generalization ratio M_A→B / M_A = {ratio:.4}");
        if let Some(path) = &args.json {
            let v = serde_json::json!({"a": a.to_json(), "b": b.to_json(), "ratio": ratio});
            write_json(path, &v)?;
        }
        return Ok(());
    }
    let r = run_one(&mut model, &args.data)?;
    print(&args.data.display().to_string(), &r);
    if let Some(path) = &args.json {
        write_json(path, &serde_json::to_value(r.to_json())?)?;
    }
    Ok(())
}

fn write_json(path: &std::path::Path, v: &serde_json::Value) -> Result<()> {
    let text = serde_json::to_string_pretty(v)?;
    genmapping::atomic::write_atomic(path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}
