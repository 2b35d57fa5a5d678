//! Replay from the command line: a simulated drive recorded as a bag goes through
//! `genmapping replay`; the output bag holds every output topic, one message per frame, and
//! its grids are what the pipeline makes of the same frames read from the dataset; the
//! ground truth in the bag is scored as the offline IoU says. Bad arguments are named. The
//! contact-sheet script (docs/real_sheet.py) lays out the renders of two replays.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use genmapping::bag::Bag;
use genmapping::eval::metrics::IouAccumulator;
use genmapping::frontend::convert::grid_cells;
use genmapping::model::MapModel;
use genmapping::model::infer::save_weights;
use genmapping::params::NodeParams;
use genmapping::pipeline::{Frame, Pipeline, PipelineConfig};
use genmapping::sim::Dataset;
use genmapping::vectorize::VectorizeConfig;
use genmapping_msgs::nav_msgs::OccupancyGrid;
use genmapping_msgs::visualization_msgs::MarkerArray;

use crate::common::python::require_test_python;

const FRAMES: usize = 4;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn genmapping(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_genmapping"))
        .current_dir(root())
        .args(args)
        .output()
        .expect("run genmapping")
}

fn os(s: &str) -> &std::ffi::OsStr {
    s.as_ref()
}

/// A drive as a dataset and as a bag of the same frames.
fn drive(dir: &Path) -> (PathBuf, PathBuf) {
    let (data, bag) = (dir.join("drive"), dir.join("drive_bag"));
    let out = genmapping(&[
        os("sim"),
        os("--rig"),
        os("params/rigs/nuscenes.yaml"),
        os("--seed"),
        os("31"),
        os("--frames"),
        os(&FRAMES.to_string()),
        os("--image-size"),
        os("400x225"),
        os("--out"),
        data.as_os_str(),
        os("--bag"),
        bag.as_os_str(),
    ]);
    assert!(
        out.status.success(),
        "sim: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    (data, bag)
}

fn untrained_weights(dir: &Path) -> PathBuf {
    let path = dir.join("lite.bpk");
    let model = MapModel::untrained(genmapping::model::NetworkConfig::named("lite").unwrap());
    save_weights(model.network(), &path).unwrap();
    path
}

/// Replays `bag` with `weights` into `out_bag` and `png`; returns its standard output.
fn replay(bag: &Path, weights: &Path, out_bag: &Path, png: &Path) -> String {
    let out = genmapping(&[
        os("replay"),
        bag.as_os_str(),
        os("--out"),
        out_bag.as_os_str(),
        os("--params"),
        os("params/genmapping.yaml"),
        os("--weights"),
        weights.as_os_str(),
        os("--png"),
        png.as_os_str(),
        os("--fast"),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "replay: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

/// One message per frame on every output topic, the input's TF carried over, one render per
/// frame.
fn check_topics_and_renders(written: &Bag, input_bag: &Path, png: &Path) {
    let count = |t: &str| written.topic(t).map_or(0, |i| i.message_count);
    for t in [
        "/genmapping_node/map/divider",
        "/genmapping_node/map/ped_crossing",
        "/genmapping_node/map/boundary",
        "/genmapping_node/map/elements",
        "/genmapping_node/map/markers",
        "/genmapping_node/debug/timing",
        "/diagnostics",
    ] {
        assert_eq!(count(t), FRAMES as u64, "{t}");
    }
    let input = Bag::open(input_bag).unwrap();
    for t in ["/tf", "/tf_static"] {
        assert_eq!(count(t), input.topic(t).unwrap().message_count, "{t}");
    }
    let pngs = std::fs::read_dir(png).unwrap().count();
    assert_eq!(pngs, FRAMES, "one render per frame");
}

/// The pipeline on the dataset's frames, from its own calibration, without the prior.
fn offline_pipeline(ds: &Dataset, weights: &Path) -> Pipeline {
    let mut params = NodeParams::default();
    params.model.weights = Some(weights.to_path_buf());
    Pipeline::load(
        &params.model,
        ds.grid().unwrap(),
        0.0,
        PipelineConfig {
            osm: None,
            vectorize: VectorizeConfig::default(),
        },
    )
    .unwrap()
}

/// The bag's divider grids are the offline pipeline's, to a percent point on a percent of the
/// cells; returns the offline mIoU against the dataset's ground truth.
fn check_grids_match_offline(written: &Bag, data: &Path, weights: &Path) -> f64 {
    // The same frames offline, from the dataset's own calibration, without the prior (the
    // replay had no --osm either).
    let ds = Dataset::open(data).unwrap();
    let mut pipeline = offline_pipeline(&ds, weights);
    let grids: Vec<OccupancyGrid> = written
        .typed::<OccupancyGrid>("/genmapping_node/map/divider")
        .unwrap()
        .map(|m| m.unwrap().message)
        .collect();
    let mut iou = IouAccumulator::new();
    for (k, grid) in grids.iter().enumerate() {
        let frame = ds.frame(k).unwrap();
        let want = pipeline
            .run(&Frame {
                stamp_ns: (frame.stamp_s * 1e9).round() as i64,
                rig: ds.rig(),
                images: frame.views(),
                fix: None,
                yaw: None,
            })
            .unwrap();
        iou.add(&want.classes, &frame.gt, None);
        let expect = grid_cells(&want, 1);
        assert_eq!(grid.data.len(), expect.len());
        // Same images, same weights; the rig rebuilt from camera_info and TF agrees with the
        // dataset's calibration to float rounding, so a cell may move by a percent point.
        let worst = grid
            .data
            .iter()
            .zip(&expect)
            .map(|(a, b)| (i32::from(*a) - i32::from(*b)).abs())
            .max()
            .unwrap();
        let moved = grid
            .data
            .iter()
            .zip(&expect)
            .filter(|(a, b)| a != b)
            .count();
        assert!(
            worst <= 1 && moved * 100 <= expect.len(),
            "frame {k}: {moved} cells differ, by up to {worst}"
        );
    }
    iou.report().miou
}

/// Markers: one LINE_STRIP per element, ids kept within each frame unique per namespace.
fn check_marker_ids_unique(written: &Bag) {
    for m in written
        .typed::<MarkerArray>("/genmapping_node/map/markers")
        .unwrap()
    {
        let markers = m.unwrap().message.markers;
        let mut ids: Vec<(String, i32)> = markers
            .iter()
            .filter(|m| m.action == 0)
            .map(|m| (m.ns.clone(), m.id))
            .collect();
        let n = ids.len();
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), n, "marker ids repeat within a frame");
    }
}

#[test]
fn replay_writes_the_pipelines_maps_and_scores_them() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, bag) = drive(tmp.path());
    let weights = untrained_weights(tmp.path());
    let (out_bag, png) = (tmp.path().join("map_bag"), tmp.path().join("png"));
    let stdout = replay(&bag, &weights, &out_bag, &png);

    let written = Bag::open(&out_bag).expect("the output bag opens");
    check_topics_and_renders(&written, &bag, &png);
    let miou = check_grids_match_offline(&written, &data, &weights);
    assert!(
        stdout.contains(&format!("ground truth ({FRAMES} frames): mIoU {miou:.3}")),
        "the replay scores the bag's ground truth as the offline pipeline does (mIoU {miou:.3}):\n{stdout}"
    );
    assert!(stdout.contains("latency per frame: median"), "{stdout}");
    check_marker_ids_unique(&written);
}

/// Mean absolute difference per channel between the sheet at (`x`, `y`) and `panel` shrunk
/// `k` times by averaging k×k blocks.
fn shrunk_distance(
    sheet: &image::RgbImage,
    x: u32,
    y: u32,
    panel: &image::RgbImage,
    k: u32,
) -> f64 {
    let (w, h) = (panel.width() / k, panel.height() / k);
    let mut sum = 0.0;
    for sy in 0..h {
        for sx in 0..w {
            for ch in 0..3 {
                let mut block = 0.0;
                for dy in 0..k {
                    for dx in 0..k {
                        block += f64::from(panel.get_pixel(sx * k + dx, sy * k + dy)[ch]);
                    }
                }
                let want = block / f64::from(k * k);
                sum += (f64::from(sheet.get_pixel(x + sx, y + sy)[ch]) - want).abs();
            }
        }
    }
    sum / f64::from(w * h * 3)
}

#[test]
fn the_sheet_script_shows_every_frame_of_two_replays_beside_the_truth() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, bag) = drive(tmp.path());
    // Trained and untrained weights draw different maps, so a panel put in the wrong slot
    // shows.
    let trained = root().join("params/weights/genmapping_lite.bpk");
    let untrained = untrained_weights(tmp.path());
    let (png_a, png_b) = (tmp.path().join("png_a"), tmp.path().join("png_b"));
    replay(&bag, &trained, &tmp.path().join("map_a"), &png_a);
    replay(&bag, &untrained, &tmp.path().join("map_b"), &png_b);
    let sheet_path = tmp.path().join("sheet.png");
    let run = |b: &Path| {
        Command::new(require_test_python())
            .current_dir(root())
            .arg("docs/real_sheet.py")
            .args([sheet_path.as_os_str(), png_a.as_os_str(), b.as_os_str()])
            .args(["--per-row", "3"])
            .output()
            .expect("run docs/real_sheet.py")
    };
    let out = run(&png_b);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let sheet = image::open(&sheet_path).unwrap().to_rgb8();
    let mosaic = |dir: &Path, k: usize| {
        image::open(dir.join(format!("frame_{k:04}.png")))
            .unwrap()
            .to_rgb8()
    };
    // Without a prior a mosaic is IPM, prediction, truth, polylines, 10 px apart.
    let first = mosaic(&png_a, 0);
    let (pw, ph) = ((first.width() - 30) / 4, first.height());
    assert_eq!(4 * pw + 30, first.width(), "four panels");
    let (sw, sh) = (pw / 4, ph / 4);
    // A tile: label strip of 14 px over three panels 2 px apart; tiles 10 px apart.
    let (tile_w, tile_h) = (3 * sw + 4, sh + 14);
    let rows = FRAMES.div_ceil(3) as u32;
    assert_eq!(
        sheet.dimensions(),
        (3 * (tile_w + 10) - 10, rows * (tile_h + 10) - 10)
    );
    let panel = |m: &image::RgbImage, i: u32| {
        image::imageops::crop_imm(m, i * (pw + 10), 0, pw, ph).to_image()
    };
    for k in 0..FRAMES {
        let (a, b) = (mosaic(&png_a, k), mosaic(&png_b, k));
        let (pred_a, pred_b, truth) = (panel(&a, 1), panel(&b, 1), panel(&a, 2));
        let x0 = (k % 3) as u32 * (tile_w + 10);
        let y0 = (k / 3) as u32 * (tile_h + 10) + 14;
        for (slot, want, other, name) in [
            (0, &pred_a, &pred_b, "first replay's prediction"),
            (1, &pred_b, &pred_a, "second replay's prediction"),
            (2, &truth, &pred_b, "truth"),
        ] {
            let x = x0 + slot * (sw + 2);
            let (d, d_other) = (
                shrunk_distance(&sheet, x, y0, want, 4),
                shrunk_distance(&sheet, x, y0, other, 4),
            );
            // The palette of 256 colours costs a few levels; the other panel is far off.
            assert!(
                d < 4.0 && d_other > 3.0 * d,
                "frame {k}, {name}: {d:.2} from it, {d_other:.2} from the other"
            );
        }
    }
    // A replay that lacks a frame of the first is refused by name, and the sheet is kept.
    std::fs::remove_file(png_b.join("frame_0002.png")).unwrap();
    let before = std::fs::read(&sheet_path).unwrap();
    let out = run(&png_b);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("lacks frame_0002.png"), "{stderr}");
    assert_eq!(std::fs::read(&sheet_path).unwrap(), before);
    // So is a render that is not a PNG, named, with no traceback.
    std::fs::write(png_a.join("frame_0000.png"), b"not a png").unwrap();
    let out = run(&png_a);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("real_sheet: ") && stderr.contains("frame_0000.png"),
        "{stderr}"
    );
    assert!(!stderr.contains("Traceback"), "{stderr}");
    assert_eq!(std::fs::read(&sheet_path).unwrap(), before);
}

#[test]
fn replay_refuses_bad_input_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let not_a_bag = tmp.path().join("nothing_here");
    std::fs::create_dir(&not_a_bag).unwrap();
    let out = genmapping(&[
        os("replay"),
        not_a_bag.as_os_str(),
        os("--out"),
        tmp.path().join("o").as_os_str(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("nothing_here"), "{err}");
    assert!(
        !tmp.path().join("o").exists(),
        "nothing written for a bad input"
    );

    let existing = tmp.path().join("exists");
    std::fs::create_dir(&existing).unwrap();
    let out = genmapping(&[
        os("replay"),
        not_a_bag.as_os_str(),
        os("--out"),
        existing.as_os_str(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("exists"), "{err}");

    let out = genmapping(&[
        os("replay"),
        not_a_bag.as_os_str(),
        os("--out"),
        tmp.path().join("o2").as_os_str(),
        os("--rate"),
        os("-1"),
    ]);
    assert!(!out.status.success());
}

#[test]
fn ground_truth_on_another_grid_than_the_nodes_is_a_named_error() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, bag) = drive(tmp.path());
    let weights = untrained_weights(tmp.path());
    // The node on 0.3 m cells (200 × 100) against ground truth on 0.15 m cells (400 × 200).
    let params = tmp.path().join("coarse.yaml");
    std::fs::write(
        &params,
        "genmapping_node:\n  ros__parameters:\n    grid:\n      resolution: 0.3\n",
    )
    .unwrap();
    let out_bag = tmp.path().join("map_bag");
    let out = genmapping(&[
        os("replay"),
        bag.as_os_str(),
        os("--out"),
        out_bag.as_os_str(),
        os("--params"),
        params.as_os_str(),
        os("--weights"),
        weights.as_os_str(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success(),
        "a grid mismatch must not score silently"
    );
    assert!(err.contains("400×200") && err.contains("200×100"), "{err}");
}

#[test]
fn the_demo_runs_on_nothing_but_the_repository() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("demo");
    // Twice: a second run replaces the first one's output.
    for _ in 0..2 {
        let out = genmapping(&[
            os("demo"),
            os("--out"),
            dir.as_os_str(),
            os("--frames"),
            os("3"),
        ]);
        let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(
            out.status.success(),
            "demo: {stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(stdout.contains("ground truth (3 frames): mIoU"), "{stdout}");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("demo.json")).unwrap()).unwrap();
    assert_eq!(json["frames"], 3);
    // The first frame's heading comes just after its images; it still has its prior.
    assert_eq!(json["frames_without_prior"], 0);
    let miou = json["scores"]["miou"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&miou), "mIoU {miou}");
    assert!(json["latency_ms"]["median"].as_f64().unwrap() > 0.0);
    let map = Bag::open(dir.join("map_bag")).unwrap();
    assert_eq!(
        map.topic("/genmapping_node/map/boundary")
            .unwrap()
            .message_count,
        3
    );
    assert_eq!(
        map.topic("/genmapping_node/debug/ipm")
            .unwrap()
            .message_count,
        3
    );
    assert_eq!(
        map.topic("/genmapping_node/debug/osm_prior")
            .unwrap()
            .message_count,
        3
    );
    assert_eq!(std::fs::read_dir(dir.join("png")).unwrap().count(), 3);

    // A demo folder from before the marker file (only the demo's names, its demo.json) is
    // still the demo's: the README's first command works over it.
    let marker = dir.join(".genmapping-demo");
    assert!(marker.is_file(), "the demo marks its folder");
    std::fs::remove_file(&marker).unwrap();
    let out = genmapping(&[
        os("demo"),
        os("--out"),
        dir.as_os_str(),
        os("--frames"),
        os("1"),
    ]);
    assert!(
        out.status.success(),
        "demo over an unmarked demo folder: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(marker.is_file());

    // A folder with something else in it is not the demo's to empty.
    let other = tmp.path().join("other");
    std::fs::create_dir(&other).unwrap();
    std::fs::write(other.join("notes.txt"), "mine").unwrap();
    let out = genmapping(&[os("demo"), os("--out"), other.as_os_str()]);
    assert!(!out.status.success());
    assert!(other.join("notes.txt").exists());
}

#[test]
fn replay_from_tiles_gives_the_extracts_grids_and_every_frame_its_prior() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, bag) = drive(tmp.path());
    let weights = untrained_weights(tmp.path());
    let tiles = tmp.path().join("tiles");
    let out = genmapping(&[
        os("osm-tiles"),
        os("--map"),
        data.join("osm.osm").as_os_str(),
        os("--out"),
        tiles.as_os_str(),
    ]);
    assert!(
        out.status.success(),
        "osm-tiles: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let replay = |name: &str, source: &[&std::ffi::OsStr]| {
        let out_bag = tmp.path().join(name);
        let mut args = vec![
            os("replay"),
            bag.as_os_str(),
            os("--out"),
            out_bag.as_os_str(),
            os("--weights"),
            weights.as_os_str(),
            os("--fast"),
        ];
        args.extend_from_slice(source);
        let out = genmapping(&args);
        let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(
            out.status.success(),
            "replay {name}: {stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        // The first frame's heading comes just after its images: it waits for it.
        assert!(!stdout.contains("without the OSM prior"), "{stdout}");
        Bag::open(&out_bag).unwrap()
    };
    let osm_file = data.join("osm.osm");
    let from_extract = replay("map_from_extract", &[os("--osm"), osm_file.as_os_str()]);
    let from_tiles = replay("map_from_tiles", &[os("--osm-tiles"), tiles.as_os_str()]);
    for topic in [
        "/genmapping_node/debug/osm_prior",
        "/genmapping_node/map/divider",
        "/genmapping_node/map/ped_crossing",
        "/genmapping_node/map/boundary",
    ] {
        let read = |b: &Bag| -> Vec<OccupancyGrid> {
            b.typed::<OccupancyGrid>(topic)
                .unwrap()
                .map(|m| m.unwrap().message)
                .collect()
        };
        let (a, t) = (read(&from_extract), read(&from_tiles));
        assert_eq!(a.len(), FRAMES, "{topic}");
        assert_eq!(
            a, t,
            "{topic}: the grids from tiles differ from the extract's"
        );
        if topic.ends_with("osm_prior") {
            for g in &a {
                assert!(!g.data.contains(&-1), "unknown cells in a complete prior");
                let road = g.data.iter().filter(|&&v| v == 100).count();
                assert!(road > 100, "{road} road cells");
                assert!(g.data.iter().all(|&v| v == 0 || v == 100));
            }
        }
    }
}
