//! The embedded default weights on the real frames committed to the repository, scored through
//! the node's pipeline with no OSM prior (no extract of these cities is at hand, and many users
//! have none): the frames were fixed before the weights were trained, and training never saw
//! them (it runs on the renderer's worlds only).

use std::path::{Path, PathBuf};

use genmapping::eval::{EvalOptions, EvalReport, evaluate};
use genmapping::model::MapModel;
use genmapping::pipeline::{Pipeline, PipelineConfig};
use genmapping::real::openlane;

/// Divider IoU the embedded weights must reach on the two OpenLane frames: the target floor
/// of the whole real set (they score 0.258; the stage-1 synthetic weights scored 0.000).
const DIVIDER_FLOOR: f64 = 0.20;
/// Boundary IoU to keep there (0.429 now; 0.278 with the stage-1 weights).
const BOUNDARY_FLOOR: f64 = 0.35;

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn score(dir: &Path) -> EvalReport {
    let model = MapModel::load("lite", None).expect("embedded weights");
    let mut pipeline = Pipeline::with_model(Box::new(model), PipelineConfig::default());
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
