//! `genmapping demo`: the whole product on nothing but the repository. A short drive of the
//! nuScenes rig through a procedural world is simulated and recorded as a bag, replayed
//! through the default weights, and the outputs written as a bag and PNG renders, with the
//! scores against the simulation's exact ground truth and the latency.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, Parser};
use genmapping::classes::ELEMENT_CLASS_NAMES;
use genmapping::frontend::replay::{ReplayOptions, ReplayReport};
use serde_json::json;

use crate::cmd_replay::{ReplaySetup, run_with};
use crate::cmd_sim::{self, SimArgs};

/// The nuScenes rig, embedded so the demo runs from any folder.
const NUSCENES_RIG: &str = include_str!("../../../../params/rigs/nuscenes.yaml");

/// Names the demo writes inside its folder (and removes when it runs again).
const ENTRIES: [&str; 6] = [
    "nuscenes.yaml",
    "drive",
    "drive_bag",
    "map_bag",
    "png",
    "demo.json",
];

/// Arguments of `genmapping demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Output folder (created; a previous demo's output in it is replaced).
    #[arg(long, value_name = "DIR", default_value = "demo")]
    out: PathBuf,
    /// Frames of the drive (0.5 s apart).
    #[arg(long, default_value_t = 12)]
    frames: usize,
    /// Seed of the world (the default weights were trained on seeds 1–60, 101, 102 and 5000).
    #[arg(long, default_value_t = 9100)]
    seed: u64,
    /// Weights file instead of the embedded lite weights.
    #[arg(long, value_name = "FILE")]
    weights: Option<PathBuf>,
}

/// `genmapping sim`'s arguments parsed from words, so the demo runs exactly that command.
#[derive(Debug, Parser)]
struct SimCommand {
    #[command(flatten)]
    sim: SimArgs,
}

/// The file that marks a folder as the demo's: it lists what the demo writes there, one name
/// a line, and is written before any of it, so an interrupted demo is cleaned up next time.
const MARKER: &str = ".genmapping-demo";

/// Whether `name` is one of `written` or the `.partial` of one (an interrupted write).
fn is_ours(name: &str, written: &[String]) -> bool {
    let base = name.strip_suffix(".partial").unwrap_or(name);
    written.iter().any(|w| w == base)
}

/// Empties `out` of a previous demo, removing only what that demo wrote; refuses a folder
/// with anything else in it, and one no demo wrote.
fn prepare(out: &Path) -> Result<()> {
    if out.exists() {
        let marker = out.join(MARKER);
        let names: Vec<String> = std::fs::read_dir(out)
            .with_context(|| format!("reading {}", out.display()))?
            .map(|e| e.map(|e| e.file_name().to_string_lossy().into_owned()))
            .collect::<std::io::Result<_>>()
            .with_context(|| format!("reading {}", out.display()))?;
        let written: Vec<String> = if marker.is_file() {
            genmapping::files::read_text(&marker)
                .with_context(|| format!("reading {}", marker.display()))?
                .lines()
                .map(str::trim)
                // A name with a separator could point outside the folder: never one of ours.
                .filter(|l| !l.is_empty() && !l.contains('/') && *l != "." && *l != "..")
                .map(str::to_owned)
                .collect()
        } else if names.is_empty() || names.iter().any(|n| n == "demo.json") {
            // A demo folder from before the marker: its demo.json says a demo wrote it.
            ENTRIES.iter().map(|e| (*e).to_owned()).collect()
        } else {
            bail!(
                "{} is not empty and no demo wrote it (no {MARKER}, no demo.json): pass another \
                 --out",
                out.display()
            );
        };
        if let Some(other) = names.iter().find(|n| *n != MARKER && !is_ours(n, &written)) {
            bail!(
                "{} holds {other:?}, which the demo did not write: pass another --out",
                out.display()
            );
        }
        for name in names.iter().filter(|n| *n != MARKER) {
            let path = out.join(name);
            if path.is_dir() && !path.is_symlink() {
                std::fs::remove_dir_all(&path)
            } else {
                std::fs::remove_file(&path)
            }
            .with_context(|| format!("removing {}", path.display()))?;
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let list: String = ENTRIES.iter().map(|e| format!("{e}\n")).collect();
    genmapping::atomic::write_atomic(&out.join(MARKER), list.as_bytes())
        .with_context(|| format!("writing {}", out.join(MARKER).display()))
}

/// The report as `demo.json`.
/// One value per element class, keyed by class name.
fn per_class(v: &[f64; 3]) -> serde_json::Value {
    ELEMENT_CLASS_NAMES
        .iter()
        .zip(v)
        .map(|(name, x)| ((*name).to_owned(), json!(x)))
        .collect::<serde_json::Map<_, _>>()
        .into()
}

fn summary(r: &ReplayReport, seed: u64) -> serde_json::Value {
    let scores = r.scores.as_ref().map(|s| {
        json!({
            "frames": s.frames,
            "miou": s.iou.miou,
            "iou": per_class(&s.iou.iou),
            "map": s.ap.map,
            "class_ap": per_class(&s.ap.class_ap),
        })
    });
    json!({
        "seed": seed,
        "frames": r.frames,
        "frames_without_prior": r.without_prior,
        "latency_ms": {"median": r.latency.median_ms, "p95": r.latency.p95_ms},
        "forward_ms": {"median": r.forward.median_ms, "p95": r.forward.p95_ms},
        "speed_vs_real_time": r.speed(),
        "scores": scores,
    })
}

/// Runs `genmapping demo`.
pub fn run(args: DemoArgs) -> Result<()> {
    let out = &args.out;
    prepare(out)?;
    let rig = out.join("nuscenes.yaml");
    genmapping::atomic::write_atomic(&rig, NUSCENES_RIG.as_bytes())
        .with_context(|| format!("writing {}", rig.display()))?;
    let (drive, drive_bag, map_bag) = (
        out.join("drive"),
        out.join("drive_bag"),
        out.join("map_bag"),
    );
    let words: Vec<std::ffi::OsString> = [
        "sim".as_ref(),
        "--rig".as_ref(),
        rig.as_os_str(),
        "--world".as_ref(),
        "procedural".as_ref(),
        "--seed".as_ref(),
        args.seed.to_string().as_ref(),
        "--frames".as_ref(),
        args.frames.to_string().as_ref(),
        "--image-size".as_ref(),
        "800x450".as_ref(),
        "--out".as_ref(),
        drive.as_os_str(),
        "--bag".as_ref(),
        drive_bag.as_os_str(),
    ]
    .into_iter()
    .map(std::ffi::OsStr::to_os_string)
    .collect();
    let sim = SimCommand::try_parse_from(words).context("the demo's sim command")?;
    cmd_sim::run(sim.sim)?;

    let mut params = genmapping::params::NodeParams::default();
    params.model.weights = args.weights;
    params.osm.map_file = Some(drive.join("osm.osm"));
    let report = run_with(
        &drive_bag,
        &map_bag,
        ReplaySetup {
            params,
            png: Some(out.join("png")),
            options: ReplayOptions {
                rate: None,
                debug_ipm: true,
            },
        },
    )?;
    let json_path = out.join("demo.json");
    let text = serde_json::to_string_pretty(&summary(&report, args.seed))?;
    genmapping::atomic::write_atomic(&json_path, text.as_bytes())
        .with_context(|| format!("writing {}", json_path.display()))?;
    println!(
        "demo: renders in {}, the map as a bag in {} (Foxglove, `ros2 bag play`), figures in {}",
        out.join("png").display(),
        map_bag.display(),
        json_path.display()
    );
    Ok(())
}
