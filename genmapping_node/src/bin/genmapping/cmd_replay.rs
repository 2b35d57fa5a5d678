//! `genmapping replay`: a recorded bag through the node's pipeline into a bag of its outputs.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use genmapping::classes::CLASS_NAMES;
use genmapping::eval::score_cell;
use genmapping::frontend::replay::{ReplayOptions, ReplayReport, replay};
use genmapping::params::{ModelConfig, NODE_NAME, NodeParams, ParamsFile};
use genmapping::ros::launch::pipeline_waiting;
use indicatif::{ProgressBar, ProgressStyle};

use crate::out::write_png;
use crate::render::map_mosaic;

/// Arguments of `genmapping replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// Input bag: a rosbag2 directory, or a bare `.mcap` / `.db3` file.
    bag: PathBuf,
    /// Output bag directory (must not exist): every output topic plus the input's TF.
    #[arg(long, value_name = "BAGDIR")]
    out: PathBuf,
    /// Node parameter file (`genmapping_node: ros__parameters: …`); default: the built-in
    /// defaults, which are those of params/genmapping.yaml.
    #[arg(long, value_name = "FILE")]
    params: Option<PathBuf>,
    /// Network configuration, overriding `model.config`.
    #[arg(long)]
    config: Option<String>,
    /// Weights file, overriding `model.weights` (default: the embedded lite weights).
    #[arg(long, value_name = "FILE")]
    weights: Option<PathBuf>,
    /// OSM map for the prior, overriding `osm.map_file`.
    #[arg(long, value_name = "FILE")]
    osm: Option<PathBuf>,
    /// Slippy tile folder for the prior (`<dir>/<z>/<x>/<y>.osm[.pbf]`, e.g. made by
    /// `genmapping osm-tiles`), overriding `osm.tiles_dir`; asked after --osm.
    #[arg(long, value_name = "DIR")]
    osm_tiles: Option<PathBuf>,
    /// Overpass API endpoint for tiles no local source has, overriding `osm.overpass_url`
    /// (https; http only on loopback unless --osm-allow-http). Data © OpenStreetMap
    /// contributors, ODbL.
    #[arg(long, value_name = "URL")]
    osm_online: Option<String>,
    /// Allow plain http to a non-loopback --osm-online host.
    #[arg(long)]
    osm_allow_http: bool,
    /// Tile cache folder, overriding `osm.cache_dir` [default: $XDG_CACHE_HOME/genmapping].
    #[arg(long, value_name = "DIR")]
    osm_cache: Option<PathBuf>,
    /// Also write one PNG per frame here (IPM, prior, prediction, ground truth, polylines).
    #[arg(long, value_name = "DIR")]
    png: Option<PathBuf>,
    /// Hold playback to this multiple of real time.
    #[arg(long, conflicts_with = "fast", value_parser = crate::bounds::rate)]
    rate: Option<f64>,
    /// As fast as the model allows (the default).
    #[arg(long)]
    fast: bool,
    /// Also write `~/debug/ipm`.
    #[arg(long)]
    debug_ipm: bool,
}

/// Loads the node parameters from `file` (the section for `/genmapping_node`).
pub fn node_params(file: Option<&Path>) -> Result<NodeParams> {
    let Some(file) = file else {
        return Ok(NodeParams::default());
    };
    let pf = ParamsFile::load(file).with_context(|| format!("reading {}", file.display()))?;
    let values = pf.values_for(&format!("/{NODE_NAME}"));
    NodeParams::from_values(&values).with_context(|| format!("parameters in {}", file.display()))
}

/// Everything a replay needs beyond the bag paths.
pub struct ReplaySetup {
    /// Node parameters (weights, OSM and config already overridden).
    pub params: NodeParams,
    /// PNG folder.
    pub png: Option<PathBuf>,
    /// Replay options.
    pub options: ReplayOptions,
}

/// Runs a replay with a progress bar and PNGs; prints and returns the report.
pub fn run_with(bag: &Path, out: &Path, setup: ReplaySetup) -> Result<ReplayReport> {
    let ReplaySetup {
        params,
        png,
        options,
    } = setup;
    if out.exists() {
        bail!(
            "{} exists: replay writes a new bag directory",
            out.display()
        );
    }
    // The bag first: a wrong path is named before the model loads.
    genmapping::bag::Bag::open(bag).with_context(|| format!("opening {}", bag.display()))?;
    // Offline, every frame waits (up to osm.timeout) for the tiles of its patch: the replay
    // shows the prior a fast enough source gives, not how fast this machine's disk was.
    let wait = std::time::Duration::try_from_secs_f64(params.osm.timeout).ok();
    let (pipeline, status) = pipeline_waiting(&params, wait).context("setting up the pipeline")?;
    // The node degrades to no prior; a replay asked for one is better refused.
    if let Some(e) = &status.osm_error {
        bail!("OSM map: {e}");
    }
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template(
            "{msg} [{bar:40}] {pos}/{len} messages, {elapsed} (eta {eta})",
        )
        .context("progress template")?
        .progress_chars("=> "),
    );
    bar.set_message("replay");
    let mut png_error = None;
    let mut index = 0usize;
    let mut on_frame = |rec: &genmapping::frontend::replay::FrameRecord<'_>| {
        let Some(dir) = &png else { return };
        if png_error.is_some() {
            return;
        }
        let img = map_mosaic(rec.out, rec.gt, rec.gt_elements);
        let path = dir.join(format!("frame_{index:04}.png"));
        index += 1;
        if let Err(e) = write_png(
            &path,
            img.width() as usize,
            img.height() as usize,
            image::ExtendedColorType::Rgb8,
            img.as_raw(),
        ) {
            png_error = Some(e);
        }
    };
    let report = replay(
        bag,
        out,
        &params,
        pipeline,
        &options,
        &mut on_frame,
        &mut |done, total| {
            bar.set_length(total);
            bar.set_position(done);
        },
    )
    .with_context(|| format!("replaying {}", bag.display()))?;
    bar.finish_and_clear();
    if let Some(e) = png_error {
        return Err(e.context("writing the PNG renders"));
    }
    print_report(bag, &report);
    Ok(report)
}

/// The report as the tools print it.
pub fn print_report(bag: &Path, r: &ReplayReport) {
    println!(
        "replay: {} frames of {} ({:.1} s of bag) in {:.1} s ({:.2}× real time) → {}",
        r.frames,
        bag.display(),
        r.bag_s,
        r.wall_s,
        r.speed(),
        r.out.display()
    );
    println!(
        "latency per frame: median {:.1} ms, p95 {:.1} ms (forward pass: median {:.1} ms, p95 {:.1} ms)",
        r.latency.median_ms, r.latency.p95_ms, r.forward.median_ms, r.forward.p95_ms
    );
    if r.degraded + r.without_prior + r.rejected + r.failed + r.sync_dropped > 0 {
        println!(
            "degraded: {} frames with a camera missing, {} without the OSM prior, {} incomplete \
             sets dropped, {} messages rejected, {} frames failed",
            r.degraded, r.without_prior, r.sync_dropped, r.rejected, r.failed
        );
    }
    if let Some(text) = r.first_rejection.as_ref().or(r.first_failure.as_ref()) {
        println!("first problem: {text}");
    }
    match &r.scores {
        Some(s) => {
            let per: Vec<String> = (0..3)
                .map(|c| format!("{} {}", CLASS_NAMES[c + 1], s.iou.cell(c)))
                .collect();
            let map = score_cell(s.ap.map, 3);
            println!(
                "ground truth ({} frames): mIoU {:.3} ({}), vector mAP {map}",
                s.frames,
                s.iou.miou,
                per.join(", "),
            );
        }
        None => println!("no ground truth in the bag: no scores"),
    }
}

/// Runs `genmapping replay`.
pub fn run(args: ReplayArgs) -> Result<()> {
    let mut params = node_params(args.params.as_deref())?;
    if let Some(c) = &args.config {
        params.model.config = ModelConfig::parse(c)
            .ok_or_else(|| anyhow::anyhow!("--config {c}: the node runs lite or paper"))?;
    }
    if let Some(w) = args.weights {
        params.model.weights = Some(w);
    }
    if let Some(m) = args.osm {
        params.osm.map_file = Some(m);
    }
    if let Some(d) = args.osm_tiles {
        params.osm.tiles_dir = Some(d);
    }
    if let Some(d) = args.osm_cache {
        params.osm.cache_dir = Some(d);
    }
    params.osm.allow_http |= args.osm_allow_http;
    if let Some(url) = args.osm_online {
        genmapping::osm::overpass::check_url(&url, params.osm.allow_http)
            .map_err(|why| anyhow::anyhow!("--osm-online {url}: {why}"))?;
        params.osm.overpass_url = Some(url);
    }
    let setup = ReplaySetup {
        params,
        png: args.png,
        options: ReplayOptions {
            rate: if args.fast { None } else { args.rate },
            debug_ipm: args.debug_ipm,
        },
    };
    run_with(&args.bag, &args.out, setup).map(|_| ())
}
