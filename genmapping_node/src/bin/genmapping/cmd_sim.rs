//! `genmapping sim`: synthetic worlds through a rig, written as a versioned dataset.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use genmapping::geometry::Rig;
use genmapping::sim::bag_out::ImageFormat;
use genmapping::sim::osm_out::{OsmErrorModel, write_osm_xml};
use genmapping::sim::{
    Corruption, DatasetWriter, Manifest, SimBagWriter, Simulator, World, lanelet2, procedural,
};
use indicatif::{ProgressBar, ProgressStyle};

use crate::GridArgs;

/// Which kind of world to simulate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum WorldKind {
    /// A procedural road network made from the seed.
    Procedural,
    /// A Lanelet2 map (`--map`, default params/osm/lanelet2_karlsruhe_mapping_example.osm).
    Lanelet2,
}

/// Arguments of `genmapping sim`.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// Rig YAML (params/rigs/*.yaml).
    #[arg(long, value_name = "FILE")]
    rig: PathBuf,
    /// World kind.
    #[arg(long, value_enum, default_value = "procedural")]
    world: WorldKind,
    /// Lanelet2 map for `--world lanelet2`.
    #[arg(long, value_name = "FILE")]
    map: Option<PathBuf>,
    /// Seed of the world, traffic, lighting and noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Number of frames (1–100000).
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    frames: u64,
    /// Output dataset folder (created; must be empty or absent).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Frame period, seconds.
    #[arg(long, default_value_t = genmapping::sim::DEFAULT_FRAME_PERIOD_S)]
    frame_period: f64,
    /// Image corruption NAME:LEVEL (brightness, camera_crash, fog, frame_lost, color_quant, snow,
    /// motion_blur; easy|hard).
    #[arg(long, value_name = "NAME:LEVEL")]
    corruption: Option<String>,
    /// Image size WxH for landscape cameras (portrait cameras get HxW); default native.
    #[arg(long, value_name = "WxH")]
    image_size: Option<String>,
    /// Also write the drive as a rosbag2 bag directory (MCAP) with the camera, calibration, TF,
    /// GPS and ground-truth topics (must not exist).
    #[arg(long, value_name = "BAGDIR")]
    bag: Option<PathBuf>,
    /// With --bag: record JPEG `CompressedImage`s on `/<cam>/image_raw/compressed` instead of raw
    /// images.
    #[arg(long, requires = "bag")]
    compressed: bool,
    /// Domain randomisation: draw the drive's look from its seed (canopy shadows, overcast or
    /// low sun, worn and yellow paint, cracked and patched asphalt, body pitch and roll the
    /// calibration does not know) instead of the plain look.
    #[arg(long)]
    randomize: bool,
    /// Turn the ego off its route's heading by up to DEG degrees (0–180), a fresh uniform draw
    /// each frame, so roads cross the grid at every angle (training data; frames jump, so
    /// not for bags).
    #[arg(long, value_name = "DEG", default_value_t = 0.0, value_parser = crate::bounds::yaw_jitter)]
    yaw_jitter: f64,
    /// Procedural worlds: raised islands on the asphalt (medians, splitter islands at side
    /// roads, refuge islands at crossings, central islands at crossroads), their curbs in the
    /// ground truth as road boundary.
    #[arg(long)]
    islands: bool,
    /// Varied road edges: curb stones bright, dark or the paving's tone, curbs 8–22 cm high,
    /// sidewalks of light or dark concrete, brick or asphalt (drawn from the seed).
    #[arg(long)]
    edges: bool,
    /// Procedural worlds: side roads leaving at 30–150° instead of square, and bends down to
    /// 30 m radius, so road edges cross the grid at every angle while the ego keeps to its
    /// lane.
    #[arg(long)]
    oblique: bool,
    /// Street furniture along the route's road edges: poles, trees, and on some sides a run
    /// of concrete barriers or a site fence at the curb (drawn from the seed).
    #[arg(long)]
    furniture: bool,
    /// A city frontage: buildings 10–55 m tall a sidewalk's width behind both road edges of
    /// the route, in near-continuous runs (drawn from the seed).
    #[arg(long)]
    city: bool,
    /// Heavy vehicles: about a third of the parked cars, and of the moving ones outside the
    /// ego's lane, become buses or box trucks 3–3.8 m tall (drawn from the seed).
    #[arg(long)]
    heavy: bool,
    /// Procedural worlds: parking lots behind the sidewalks of the route's straights, each
    /// with a driveway, stall lines and parked cars; their outline in the ground truth as road
    /// boundary, the stall lines not labelled.
    #[arg(long)]
    lots: bool,
    /// Procedural worlds: a main road of one to four lanes each way (drawn from the seed), the
    /// ego in any lane of its direction, so the road edges lie anywhere from 2 m to 15 m
    /// from the ego.
    #[arg(long)]
    wide: bool,
    #[command(flatten)]
    grid: GridArgs,
}

/// Longest side of a simulated camera image, pixels (a 4K camera is 3840).
const MAX_IMAGE_SIDE: u32 = 8192;

/// Parses `WxH`.
fn parse_size(s: &str) -> Result<(u32, u32)> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .with_context(|| format!("--image-size {s:?}: expected WxH, e.g. 800x450"))?;
    let w: u32 = w
        .trim()
        .parse()
        .with_context(|| format!("--image-size {s:?}: width"))?;
    let h: u32 = h
        .trim()
        .parse()
        .with_context(|| format!("--image-size {s:?}: height"))?;
    anyhow::ensure!(w > 0 && h > 0, "--image-size {s:?}: empty size");
    // Each camera's image is held in memory while it is rendered: a typo like 80000x45000
    // must be refused, not attempted.
    anyhow::ensure!(
        w <= MAX_IMAGE_SIDE && h <= MAX_IMAGE_SIDE,
        "--image-size {s:?}: at most {MAX_IMAGE_SIDE} pixels per side"
    );
    Ok((w, h))
}

/// The rig at `size` (landscape cameras WxH, portrait cameras HxW).
pub fn resize_rig(rig: &Rig, size: Option<(u32, u32)>) -> Result<Rig> {
    let Some((w, h)) = size else {
        return Ok(rig.clone());
    };
    let (long, short) = (w.max(h), w.min(h));
    let sizes: Vec<(u32, u32)> = rig
        .cameras
        .iter()
        .map(|c| {
            if c.model.width >= c.model.height {
                (long, short)
            } else {
                (short, long)
            }
        })
        .collect();
    Ok(rig.resized(&sizes)?)
}

/// Builds the world of the arguments (with the islands, oblique roads, parking lots and wide
/// roads of `variety` in a procedural world).
pub fn make_world(
    kind: WorldKind,
    map: Option<&Path>,
    seed: u64,
    route_m: f64,
    variety: procedural::Variety,
) -> Result<World> {
    if variety.islands && kind != WorldKind::Procedural {
        bail!("--islands adds islands to procedural worlds only (a Lanelet2 map has its own)");
    }
    if variety.oblique && kind != WorldKind::Procedural {
        bail!("--oblique changes procedural worlds only (a Lanelet2 map has its own geometry)");
    }
    if variety.lots && kind != WorldKind::Procedural {
        bail!("--lots adds parking lots to procedural worlds only (a Lanelet2 map has its own)");
    }
    if variety.wide && kind != WorldKind::Procedural {
        bail!("--wide widens procedural worlds only (a Lanelet2 map has its own lanes)");
    }
    Ok(match kind {
        WorldKind::Procedural => procedural::generate_with(seed, route_m, variety),
        WorldKind::Lanelet2 => {
            let default = Path::new("params/osm/lanelet2_karlsruhe_mapping_example.osm");
            let path = map.unwrap_or(default);
            lanelet2::load_world(path, seed)
                .with_context(|| format!("loading {}", path.display()))?
        }
    })
}

/// Runs `genmapping sim`.
pub fn run(args: SimArgs) -> Result<()> {
    let grid = args.grid.grid()?;
    anyhow::ensure!(
        args.frame_period.is_finite() && args.frame_period > 0.0,
        "--frame-period must be positive"
    );
    let corruption: Option<Corruption> = args.corruption.as_deref().map(str::parse).transpose()?;
    let native = Rig::load(&args.rig).context("loading the rig")?;
    let size = args.image_size.as_deref().map(parse_size).transpose()?;
    let rig = resize_rig(&native, size)?;
    let sim = simulator(&args, &rig, grid, corruption)?;
    let origin = sim.world().geo_origin;
    let manifest = Manifest {
        world: sim.world().kind.clone(),
        map: args.map.as_ref().map(|p| p.display().to_string()),
        seed: args.seed,
        frame_period_s: args.frame_period,
        corruption: corruption.map(|c| c.to_string()),
        randomized: args.randomize,
        yaw_jitter_deg: args.yaw_jitter,
        islands: args.islands,
        edges: args.edges,
        oblique: args.oblique,
        furniture: args.furniture,
        city: args.city,
        heavy: args.heavy,
        lots: args.lots,
        wide: args.wide,
        ..Manifest::new(&rig, grid, [origin.lat_deg, origin.lon_deg])
    };
    // Every output is checked before any is written: a bag folder that is already there
    // would otherwise fail after the dataset folder had been made.
    if let Some(dir) = &args.bag {
        anyhow::ensure!(
            !dir.exists(),
            "bag folder {} already exists (rosbag2 writes a new folder)",
            dir.display()
        );
    }
    let osm = write_osm_xml(sim.world(), args.seed, &OsmErrorModel::default());
    let mut writer = DatasetWriter::create(&args.out, manifest, &rig, Some(&osm))?;
    let mut bag = match &args.bag {
        Some(dir) => {
            let format = if args.compressed {
                ImageFormat::Jpeg
            } else {
                ImageFormat::Raw
            };
            Some(
                SimBagWriter::create(dir, &rig, format)
                    .with_context(|| format!("creating the bag {}", dir.display()))?,
            )
        }
        None => None,
    };
    let (t_render, t_write) = write_frames(&args, &sim, &mut writer, bag.as_mut())?;
    if let Some(bag) = bag {
        let dir = bag.finish()?;
        println!("sim: bag → {}", dir.display());
    }
    let n = args.frames.max(1) as f64;
    println!(
        "sim: {} frames of {} ({} cameras) → {}; per frame: render {:.3} s, write {:.3} s",
        args.frames,
        rig.name,
        rig.cameras.len(),
        args.out.display(),
        t_render / n,
        t_write / n
    );
    Ok(())
}

/// The simulator of the arguments' world through `rig`, refused when its route is too
/// short for the frames asked for.
fn simulator(
    args: &SimArgs,
    rig: &Rig,
    grid: genmapping::grid::BevGrid,
    corruption: Option<Corruption>,
) -> Result<Simulator> {
    // Ego speed is at most 11 m/s: ask for enough road for every frame.
    let route = args.frames as f64 * args.frame_period * 11.0 + 20.0;
    let world = make_world(
        args.world,
        args.map.as_deref(),
        args.seed,
        route,
        procedural::Variety {
            islands: args.islands,
            oblique: args.oblique,
            lots: args.lots,
            wide: args.wide,
        },
    )?;
    // Each variety draws from its own stream and changes its own part of the world, so one
    // does not depend on which others are on.
    let variety = [
        (args.edges, World::with_varied_edges as fn(World) -> World),
        (args.furniture, World::with_street_furniture),
        (args.city, World::with_city_frontage),
        (args.heavy, World::with_heavy_vehicles),
    ];
    let world = variety
        .into_iter()
        .filter(|&(on, _)| on)
        .fold(world, |w, (_, with)| with(w));
    let t0 = Instant::now();
    let mut sim = Simulator::new(world, rig, grid, args.frame_period, args.seed, corruption);
    if args.randomize {
        sim = sim.with_appearance(genmapping::sim::Appearance::random(args.seed));
    }
    if args.yaw_jitter > 0.0 {
        anyhow::ensure!(
            args.bag.is_none(),
            "--yaw-jitter turns the ego afresh every frame, which no bag of a drive can hold: leave out --bag"
        );
        sim = sim.with_yaw_jitter(args.yaw_jitter.to_radians());
    }
    tracing::info!(
        "rays of {} cameras ready in {:.2} s",
        rig.cameras.len(),
        t0.elapsed().as_secs_f64()
    );
    let max = sim.max_frames();
    if args.frames > max as u64 {
        bail!(
            "the {} world's ego route allows {max} frames at {} s, not {}",
            sim.world().kind,
            args.frame_period,
            args.frames
        );
    }
    Ok(sim)
}

/// Simulates and writes every frame, with a progress bar; returns the seconds spent
/// rendering and writing.
fn write_frames(
    args: &SimArgs,
    sim: &Simulator,
    writer: &mut DatasetWriter,
    mut bag: Option<&mut SimBagWriter>,
) -> Result<(f64, f64)> {
    let bar = ProgressBar::new(args.frames);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} frames, {elapsed} (eta {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_message("sim");
    let (mut t_render, mut t_write) = (0.0, 0.0);
    for k in 0..args.frames {
        let t = Instant::now();
        let frame = sim.frame(k as usize);
        let t1 = Instant::now();
        writer.write_frame(&frame)?;
        if let Some(bag) = bag.as_mut() {
            bag.write_frame(&frame)?;
        }
        t_render += (t1 - t).as_secs_f64();
        t_write += t1.elapsed().as_secs_f64();
        bar.inc(1);
    }
    bar.finish();
    Ok((t_render, t_write))
}
