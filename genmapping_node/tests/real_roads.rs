//! The embedded default weights on the real frames committed to the repository, scored through
//! the node's pipeline with no OSM prior (no extract of these cities is at hand, and many users
//! have none), from the converted dataset and from a bag replayed through the node's input
//! path: the frames were fixed before the weights were trained, and training never saw them (it
//! runs on the renderer's worlds only).

use std::path::{Path, PathBuf};

use genmapping::eval::{EvalOptions, EvalReport, evaluate};
use genmapping::frontend::replay::{ReplayOptions, replay};
use genmapping::model::MapModel;
use genmapping::params::{NODE_NAME, NodeParams, ParamsFile};
use genmapping::pipeline::{Pipeline, PipelineConfig};
use genmapping::real::openlane;

/// Divider IoU the embedded weights must reach on the two OpenLane frames: the target floor
/// of the whole real set (they score 0.258, 0.237 from the bag; the stage-1 synthetic weights
/// scored 0.000).
const DIVIDER_FLOOR: f64 = 0.20;
/// Boundary IoU to keep there (0.429 now, 0.421 from the bag; 0.278 with the stage-1 weights).
const BOUNDARY_FLOOR: f64 = 0.35;

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn embedded() -> Pipeline {
    let model = MapModel::load("lite", None).expect("embedded weights");
    Pipeline::with_model(Box::new(model), PipelineConfig::default())
}

fn score(dir: &Path) -> EvalReport {
    let mut pipeline = embedded();
    let opts = EvalOptions {
        no_osm: true,
        ..EvalOptions::default()
    };
    evaluate(&mut pipeline, dir, &opts, |_, _| {}).expect("evaluates")
}

#[test]
fn the_embedded_weights_map_the_lane_lines_and_road_edges_of_the_real_openlane_frames() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("openlane");
    let fixture = data("openlane");
    openlane::convert(&fixture.join("images"), &fixture.join("lane3d"), &out, None).unwrap();
    let r = score(&out);
    let [divider, _, boundary] = r.iou.iou;
    println!("OpenLane, 2 frames: divider IoU {divider:.3}, boundary IoU {boundary:.3}");
    assert_eq!(r.frames, 2);
    assert!(divider >= DIVIDER_FLOOR, "divider IoU {divider:.3}");
    assert!(boundary >= BOUNDARY_FLOOR, "boundary IoU {boundary:.3}");
}

/// Divider and boundary IoU of a replay of `bag` through the node's input path with `params`.
fn replayed(bag: &Path, out: &Path, params: &NodeParams) -> [f64; 2] {
    let opts = ReplayOptions {
        rate: None,
        debug_ipm: false,
    };
    let r = replay(
        bag,
        out,
        params,
        embedded(),
        &opts,
        &mut |_| {},
        &mut |_, _| {},
    )
    .expect("replays");
    assert_eq!((r.frames, r.failed, r.rejected), (2, 0, 0));
    let s = r.scores.expect("the bag has ground truth");
    assert_eq!(s.frames, 2);
    [s.iou.iou[0], s.iou.iou[2]]
}

#[test]
fn the_node_maps_the_real_openlane_frames_from_their_bag_at_the_default_decode() {
    // The bag carries the frames' original JPEGs, which the node decodes at a reduced DCT
    // scale: at the default 2 px per cell OpenLane's 1920×1280 front camera decodes at 1/4.
    let tmp = tempfile::tempdir().unwrap();
    let (out, bag) = (tmp.path().join("openlane"), tmp.path().join("bag"));
    let fixture = data("openlane");
    openlane::convert(
        &fixture.join("images"),
        &fixture.join("lane3d"),
        &out,
        Some(&bag),
    )
    .unwrap();
    let file = ParamsFile::load(out.join("node_params.yaml")).unwrap();
    let params = NodeParams::from_values(&file.values_for(&format!("/{NODE_NAME}"))).unwrap();
    assert_eq!(params.ipm.decode_pixels_per_cell, 2.0);
    let [divider, boundary] = replayed(&bag, &tmp.path().join("map"), &params);
    println!("OpenLane replayed: divider IoU {divider:.3}, boundary IoU {boundary:.3}");
    assert!(divider >= DIVIDER_FLOOR, "divider IoU {divider:.3}");
    assert!(boundary >= BOUNDARY_FLOOR, "boundary IoU {boundary:.3}");
    // A pixel per cell (1/8, 240×160) blurs the paint the lane lines are read from.
    let mut coarse = params.clone();
    coarse.ipm.decode_pixels_per_cell = 1.0;
    let [coarse_divider, _] = replayed(&bag, &tmp.path().join("map_coarse"), &coarse);
    println!("at 1 px per cell: divider IoU {coarse_divider:.3}");
    assert!(
        coarse_divider < divider,
        "divider IoU {coarse_divider:.3} at 1 px per cell against {divider:.3} at 2"
    );
}
