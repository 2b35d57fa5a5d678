//! `genmapping`: the project's tools (IPM, OSM prior, sim, train, model, …).

mod bounds;
mod cmd_argoverse2;
mod cmd_bag_info;
mod cmd_demo;
mod cmd_eval;
mod cmd_ipm;
mod cmd_model;
mod cmd_nuscenes;
mod cmd_openlane;
mod cmd_osm;
mod cmd_osm_tiles;
mod cmd_render;
mod cmd_replay;
mod cmd_sim;
mod cmd_train;
mod out;
mod render;

use anyhow::Result;
use clap::{Args, Parser, Subcommand};
use genmapping::grid::BevGrid;

/// GenMapping tools: look at what the mapping core does, on your own rig and map.
#[derive(Debug, Parser)]
#[command(name = "genmapping", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The whole product on nothing but the repository: simulate a drive, replay it through the default weights, write the map bag, PNG renders and the scores.
    #[command(after_help = "Example:\n  genmapping demo --out demo")]
    Demo(cmd_demo::DemoArgs),
    /// Project camera images onto the road plane (Inverse Perspective Mapping) and write the BEV image.
    #[command(
        after_help = "Example:\n  genmapping ipm --rig params/rigs/nuscenes.yaml \\\n    \
        --image CAM_FRONT=front.png --image CAM_BACK=back.png --out ipm.png --mask-out mask.png"
    )]
    Ipm(cmd_ipm::IpmArgs),
    /// Rasterize the OpenStreetMap road prior around a GPS fix into the BEV grid.
    #[command(
        after_help = "Example:\n  genmapping osm --map params/osm/helsinki.osm.pbf \\\n    \
        --lat 60.1699 --lon 24.9384 --yaw-deg 90 --out osm.png"
    )]
    Osm(cmd_osm::OsmArgs),
    /// Cut an OSM extract into a slippy-map tile folder (`<out>/<z>/<x>/<y>.osm`).
    #[command(
        name = "osm-tiles",
        after_help = "Example:\n  genmapping osm-tiles --map params/osm/helsinki.osm.pbf --out tiles --z 15\n  \
        genmapping osm --tiles tiles --lat 60.1699 --lon 24.9384 --yaw-deg 90 --out osm.png"
    )]
    OsmTiles(cmd_osm_tiles::OsmTilesArgs),
    /// Show the topics, types, message counts and duration of a rosbag2 bag (like `ros2 bag info`).
    #[command(
        name = "bag-info",
        after_help = "Example:\n  genmapping bag-info recordings/drive_0 --check"
    )]
    BagInfo(cmd_bag_info::BagInfoArgs),
    /// Simulate a road world through a rig and write a dataset with exact ground truth.
    #[command(
        after_help = "Example:\n  genmapping sim --rig params/rigs/nuscenes.yaml --world procedural \\\n    \
        --seed 7 --frames 20 --out data/sim-nusc --image-size 800x450"
    )]
    Sim(cmd_sim::SimArgs),
    /// Draw one dataset frame as a mosaic: cameras, IPM, OSM prior and ground truth.
    #[command(
        after_help = "Example:\n  genmapping render data/sim-nusc --frame 3 --out mosaic.png"
    )]
    Render(cmd_render::RenderArgs),
    /// Train the network on simulated datasets.
    #[command(
        after_help = "Example:\n  genmapping train --data data/sim-a,data/sim-b --config lite \\\n    \
        --epochs 10 --batch 1 --out weights/lite.bpk"
    )]
    Train(cmd_train::TrainArgs),
    /// Evaluate a model on a simulated dataset: IoU, mIoU, vector AP, speed, generalization ratio.
    #[command(
        after_help = "Example:\n  genmapping eval --data data/sim-av2 --weights weights/lite.bpk --json eval.json\n  \
        genmapping eval --ratio --train-data data/sim-nusc --data data/sim-av2"
    )]
    Eval(cmd_eval::EvalArgs),
    /// Replay a rosbag2 bag through the node's pipeline into a bag of its output topics (and PNGs).
    #[command(
        after_help = "Example:\n  genmapping replay drive_bag --out map_bag --osm drive/osm.osm --png renders"
    )]
    Replay(cmd_replay::ReplayArgs),
    /// Convert nuScenes scenes (devkit tables, six cameras, map ground truth) into datasets and rosbag2 bags.
    #[command(
        after_help = "Example:\n  genmapping nuscenes --dataroot NUSCENES_DIR --version v1.0-trainval \\\n    \
        --scene scene-0523 --out data/scene-0523 --bag bags/scene-0523\n  \
        genmapping replay bags/scene-0523 --out map_bag"
    )]
    Nuscenes(cmd_nuscenes::NuscenesArgs),
    /// Convert one OpenLane segment (Waymo front camera, 3D lane annotations) into a dataset and a rosbag2 bag.
    #[command(
        after_help = "Example:\n  genmapping openlane --images OPENLANE/images/validation/SEGMENT \\\n    \
        --lane3d OPENLANE/lane3d_1000/validation/SEGMENT --out data/SEGMENT --bag bags/SEGMENT\n  \
        genmapping replay bags/SEGMENT --out map_bag"
    )]
    Openlane(cmd_openlane::OpenlaneArgs),
    /// Convert one Argoverse 2 sensor log (7 ring cameras, vector-map ground truth) into a dataset and a rosbag2 bag.
    #[command(
        after_help = "Example:\n  genmapping argoverse2 --log AV2/sensor/val/LOG_ID --out data/LOG_ID --bag bags/LOG_ID\n  \
        genmapping replay bags/LOG_ID --out map_bag"
    )]
    Argoverse2(cmd_argoverse2::Argoverse2Args),
    /// Print a network configuration, its parameter counts per branch and a timed forward pass.
    #[command(after_help = "Example:\n  genmapping model --config lite")]
    Model(cmd_model::ModelArgs),
}

/// BEV grid overrides shared by every tool that writes a grid.
///
/// A range is one `MIN,MAX` token (`--range-x -20,20`): hyphen values are allowed because clap
/// does not see "-20,20" as a negative number.
#[derive(Debug, Clone, Args)]
pub struct GridArgs {
    /// Forward range in metres, as MIN,MAX (half-open).
    #[arg(long, value_name = "MIN,MAX", value_delimiter = ',', num_args = 1, default_value = "-30,30", allow_hyphen_values = true, action = clap::ArgAction::Set)]
    pub range_x: Vec<f64>,
    /// Lateral range in metres, as MIN,MAX (half-open).
    #[arg(long, value_name = "MIN,MAX", value_delimiter = ',', num_args = 1, default_value = "-15,15", allow_hyphen_values = true, action = clap::ArgAction::Set)]
    pub range_y: Vec<f64>,
    /// Cell size in metres.
    #[arg(long, default_value_t = 0.15)]
    pub resolution: f64,
}

impl GridArgs {
    /// The grid these arguments describe.
    pub fn grid(&self) -> Result<BevGrid> {
        for (name, r) in [("--range-x", &self.range_x), ("--range-y", &self.range_y)] {
            anyhow::ensure!(
                r.len() == 2,
                "{name} takes MIN,MAX (two numbers), got {r:?}"
            );
        }
        Ok(BevGrid::new(
            [self.range_x[0], self.range_x[1]],
            [self.range_y[0], self.range_y[1]],
            self.resolution,
        )?)
    }
}

fn main() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    if !genmapping::allocator::keep_freed_memory() {
        tracing::debug!("allocator thresholds not set: freed memory goes back to the kernel");
    }
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo(args) => cmd_demo::run(args),
        Command::Replay(args) => cmd_replay::run(args),
        Command::Ipm(args) => cmd_ipm::run(args),
        Command::Osm(args) => cmd_osm::run(args),
        Command::OsmTiles(args) => cmd_osm_tiles::run(args),
        Command::BagInfo(args) => cmd_bag_info::run(args),
        Command::Sim(args) => cmd_sim::run(args),
        Command::Render(args) => cmd_render::run(args),
        Command::Train(args) => cmd_train::run(args),
        Command::Model(args) => cmd_model::run(args),
        Command::Eval(args) => cmd_eval::run(args),
        Command::Argoverse2(args) => cmd_argoverse2::run(args),
        Command::Nuscenes(args) => cmd_nuscenes::run(args),
        Command::Openlane(args) => cmd_openlane::run(args),
    };
    if let Err(err) = result {
        eprintln!("error: {err:#}");
        std::process::exit(1);
    }
}
