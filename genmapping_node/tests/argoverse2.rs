//! `genmapping argoverse2` on the synthetic log of `tests/data/argoverse2/` (AV2 layout, made-up
//! values; see its README.md): frames, calibration, motion-compensated extrinsics, ground truth
//! cells computed by hand from the fixture map, GPS, the dataset and bag read back, and bad
//! inputs refused with named errors and nothing left behind.

use crate::common;

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use genmapping::grid::BevGrid;
use genmapping::osm::LatLon;
use genmapping::osm::geodesy::EnuFrame;
use genmapping::real::argoverse2::{self, RING_CAMERAS};
use genmapping::real::{RealError, RealFrame};

const LOG_ID: &str = "5a1e1e55-0000-4000-8000-00000000a2f0";
const T0: i64 = 315_968_112_000_000_000;

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/argoverse2")
        .join(LOG_ID)
}

fn copy_dir(from: &Path, to: &Path) {
    fs::create_dir_all(to).expect("mkdir");
    for e in fs::read_dir(from).expect("read_dir") {
        let e = e.expect("entry");
        let target = to.join(e.file_name());
        if e.file_type().expect("type").is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            fs::copy(e.path(), &target).expect("copy");
        }
    }
}

/// A writable copy of the fixture log in a temp dir (named like the log).
fn log_copy(tmp: &Path) -> PathBuf {
    let log = tmp.join(LOG_ID);
    copy_dir(&fixture(), &log);
    log
}

fn frames() -> Vec<RealFrame> {
    let plan = argoverse2::plan_log(&fixture(), 0.5).expect("plan");
    let mut out = Vec::new();
    argoverse2::convert_plan(&plan, |_, f| {
        out.push(f);
        Ok(())
    })
    .expect("convert");
    out
}

fn cell(f: &RealFrame, x: f64, y: f64) -> u8 {
    let grid = BevGrid::default();
    let (r, c) = grid.cell_of(x, y).expect("inside the grid");
    f.gt[r * grid.cols + c]
}

#[test]
fn frames_cameras_and_stamps() {
    let frames = frames();
    // Four ring_front_center images 0.5 s apart; the fourth has no other camera within 50 ms.
    assert_eq!(frames.len(), 3);
    for (k, f) in frames.iter().enumerate() {
        assert_eq!(f.index, k);
        // ring_front_center is the newest camera of each fixture frame.
        assert_eq!(f.stamp_ns, T0 + 100_000_000 + k as i64 * 500_000_000);
        let names: Vec<&str> = f
            .rig
            .cameras
            .iter()
            .map(|c| c.model.name.as_str())
            .collect();
        assert_eq!(names, RING_CAMERAS);
        assert_eq!(f.images.len(), 7);
        assert_eq!(f.mounted.source, "Argoverse 2 (Argo AI), CC BY-NC-SA 4.0");
        for (img, cam) in f.images.iter().zip(&f.mounted.cameras) {
            assert_eq!((img.width, img.height), (cam.model.width, cam.model.height));
            assert_eq!(
                cam.model.frame_id,
                format!("{}_optical_frame", cam.model.name)
            );
        }
        assert_eq!((f.images[0].width, f.images[0].height), (48, 64));
        assert_eq!((f.images[1].width, f.images[1].height), (64, 48));
        assert_eq!(f.images[5].stamp_ns, f.stamp_ns - 20_000_000);
        // One pose per distinct camera stamp (stamp_ns is ring_front_center's), sorted.
        assert_eq!(f.ego_poses.len(), 7);
        assert!(f.ego_poses.windows(2).all(|w| w[0].0 < w[1].0));
        assert_eq!(f.ego_poses.last().map(|p| p.0), Some(f.stamp_ns));
    }
}

#[test]
fn extrinsics_on_the_ground_and_moved_with_the_ego() {
    let f = &frames()[0];
    let mounted = &f.mounted.cameras[5]; // ring_rear_left, 20 ms older than stamp_ns
    let moved = &f.rig.cameras[5];
    let (m, r) = (
        mounted.base_link_from_camera.translation.vector,
        moved.base_link_from_camera.translation.vector,
    );
    // Mount at egovehicle (1.10, 0.12, 1.43); base_link is 0.33 m below the rear axle.
    assert!(
        (m.x - 1.10).abs() < 1e-9 && (m.y - 0.12).abs() < 1e-9,
        "{m:?}"
    );
    assert!((m.z - 1.76).abs() < 1e-9, "{m:?}");
    // At 10 m/s, 20 ms before stamp_ns the car was 0.2 m further back.
    assert!((r.x - (m.x - 0.2)).abs() < 1e-6, "{r:?} vs {m:?}");
    assert!((r.y - m.y).abs() < 1e-6 && (r.z - m.z).abs() < 1e-6);
    // ring_front_center is the reference: unmoved.
    let c0 = f.rig.cameras[0].base_link_from_camera.translation.vector;
    let m0 = f.mounted.cameras[0]
        .base_link_from_camera
        .translation
        .vector;
    assert!((c0 - m0).norm() < 1e-9);
    // Rotations are not changed by straight driving.
    let dr = mounted
        .base_link_from_camera
        .rotation
        .angle_to(&moved.base_link_from_camera.rotation);
    assert!(dr < 1e-9);
}

#[test]
fn ground_truth_cells_from_the_fixture_map() {
    for f in frames() {
        let ego_x = 11.0 + 10.0 * (f.stamp_ns - T0 - 100_000_000) as f64 * 1e-9;
        // Dashed centre line y = 0 and the SOLID_WHITE edge y = −3.5: dividers.
        assert_eq!(cell(&f, 10.0, 0.0), 1, "centre line 10 m ahead");
        assert_eq!(cell(&f, -10.0, -3.5), 1, "solid line behind");
        // Lane B's left mark is NONE: no divider at y = 3.5.
        assert_eq!(cell(&f, 10.0, 3.5), 0);
        // Lane middles: background.
        assert_eq!(cell(&f, 5.0, -1.75), 0);
        assert_eq!(cell(&f, 5.0, 1.75), 0);
        // Drivable-area edges y = ±5.5: boundary; off the road beyond: background.
        assert_eq!(cell(&f, 10.0, 5.5), 3);
        assert_eq!(cell(&f, -20.0, -5.5), 3);
        assert_eq!(cell(&f, 10.0, 8.0), 0);
        // The crossing (city x 30…34) outline, not its inside.
        assert_eq!(cell(&f, 30.0 - ego_x, -1.75), 2, "crossing edge1");
        assert_eq!(cell(&f, 34.0 - ego_x, 1.75), 2, "crossing edge2");
        assert_eq!(cell(&f, 32.0 - ego_x, -1.75), 0, "inside the crossing");
        let classes: Vec<_> = f.elements.iter().map(|e| e.class).collect();
        for c in ["divider", "ped_crossing", "boundary"] {
            assert!(classes.iter().any(|k| k.name() == c), "{c} in {classes:?}");
        }
        // Clipping may split an element into pieces sharing its id; an id is one element's.
        for a in &f.elements {
            for b in &f.elements {
                assert!(a.id != b.id || a.class == b.class, "id {} reused", a.id);
            }
        }
    }
}

#[test]
fn pose_and_gps_follow_the_city_frame() {
    let frames = frames();
    // Consecutive frames 0.5 s apart at 10 m/s: 5 m, heading along the road.
    let d = (frames[1].pose.x - frames[0].pose.x).hypot(frames[1].pose.y - frames[0].pose.y);
    assert!((d - 5.0).abs() < 1e-3, "{d}");
    // The ego at city (11, 0) in Pittsburgh; reference: pyproj's inverse UTM (zone 17) of the
    // devkit's PIT origin + (11, 0), as av2's convert_city_coords_to_wgs84 computes it.
    let want = LatLon {
        lat_deg: 40.441_777_922_432_436,
        lon_deg: -80.012_814_085_545_13,
    };
    let g = frames[0].gps;
    let off = EnuFrame::at(want).to_enu(LatLon {
        lat_deg: g.lat,
        lon_deg: g.lon,
    });
    assert!(
        off.x.hypot(off.y) < 0.05,
        "GPS {g:?} is {off:?} from {want:?}"
    );
    // City x is grid east, 0.64° off true east in PIT: the heading shows the convergence.
    assert!(
        (frames[0].pose.yaw.to_degrees() + 0.64).abs() < 0.02,
        "{}",
        frames[0].pose.yaw
    );
}

#[test]
fn dataset_and_bag_read_back() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("ds");
    let bag = tmp.path().join("bag");
    let mut calls = Vec::new();
    let dir = argoverse2::convert(&fixture(), &out, Some(&bag), 0.5, |k, n| calls.push((k, n)))
        .expect("convert");
    assert_eq!(dir, out);
    assert_eq!(calls, vec![(1, 3), (2, 3), (3, 3)]);
    let ds = genmapping::sim::Dataset::open(&out).expect("open");
    assert_eq!(ds.len(), 3);
    assert_eq!(ds.labelled(), [true, true, true]);
    let names: Vec<&str> = ds
        .rig()
        .cameras
        .iter()
        .map(|c| c.model.name.as_str())
        .collect();
    assert_eq!(names, RING_CAMERAS);
    let reference = frames();
    for (k, expected) in reference.iter().enumerate().take(3) {
        let lf = ds.load(k).expect("load");
        assert_eq!(lf.meta.stamp_ns, Some(expected.stamp_ns));
        let rl = &lf.rig.cameras[5].base_link_from_camera.translation.vector;
        let want = expected.rig.cameras[5]
            .base_link_from_camera
            .translation
            .vector;
        assert!(
            (rl - want).norm() < 1e-6,
            "per-frame calibration {rl:?} vs {want:?}"
        );
        let sizes: Vec<(usize, usize)> = lf
            .frame
            .images
            .iter()
            .map(|i| (i.width, i.height))
            .collect();
        assert_eq!(sizes[0], (48, 64));
        assert!(sizes[1..].iter().all(|&s| s == (64, 48)), "{sizes:?}");
        // The stored raster is the one the conversion made, cell for cell.
        assert!(
            lf.frame.gt == expected.gt,
            "gt read back differs from the conversion's"
        );
    }
    let b = genmapping::bag::Bag::open(&bag).expect("bag");
    for t in [
        "/ring_front_center/image_raw/compressed",
        "/tf_static",
        "/tf",
        "/gps/fix",
        "/ground_truth/semantic",
    ] {
        assert!(
            b.topic(t).is_some(),
            "{t} in {:?}",
            b.topics().iter().map(|t| &t.name).collect::<Vec<_>>()
        );
    }
}

#[test]
fn the_binary_converts_and_prints_the_params() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("ds");
    let res = std::process::Command::new(env!("CARGO_BIN_EXE_genmapping"))
        .arg("argoverse2")
        .arg("--log")
        .arg(fixture())
        .arg("--out")
        .arg(&out)
        .output()
        .expect("run");
    let stdout = String::from_utf8_lossy(&res.stdout);
    assert!(
        res.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&res.stderr)
    );
    assert!(stdout.contains("3 frames into"), "{stdout}");
    assert!(
        stdout.contains("ring_rear_right"),
        "params snippet: {stdout}"
    );
    assert_eq!(genmapping::sim::Dataset::open(&out).expect("open").len(), 3);
}

/// Converts a broken copy; the error must name `what` and leave no dataset or partial behind.
fn refused(tmp: &Path, log: &Path, what: &[&str]) -> RealError {
    let out = tmp.join("out");
    let err = argoverse2::convert(log, &out, Some(&tmp.join("bag")), 0.5, |_, _| {})
        .expect_err("must fail");
    let msg = err.to_string();
    for w in what {
        assert!(msg.contains(w), "{w:?} not in {msg:?}");
    }
    common::assert_nothing_left(&[&out, &tmp.join("bag")], &msg);
    err
}

#[test]
fn missing_intrinsics() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let log = log_copy(tmp.path());
    fs::remove_file(log.join("calibration/intrinsics.feather")).expect("rm");
    let err = refused(tmp.path(), &log, &["intrinsics.feather"]);
    assert!(matches!(err, RealError::Io { .. }), "{err:?}");
}

#[test]
fn truncated_feather() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let log = log_copy(tmp.path());
    let p = log.join("city_SE3_egovehicle.feather");
    let bytes = fs::read(&p).expect("read");
    fs::write(&p, &bytes[..bytes.len() / 2]).expect("write");
    let err = refused(
        tmp.path(),
        &log,
        &["city_SE3_egovehicle.feather", "Feather"],
    );
    assert!(matches!(err, RealError::Format { .. }), "{err:?}");
}

#[test]
fn column_of_the_wrong_type_and_missing_column() {
    use arrow_array::{ArrayRef, RecordBatch, StringArray};
    let write = |path: &Path, cols: Vec<(&str, ArrayRef)>| {
        let batch = RecordBatch::try_from_iter(cols).expect("batch");
        let mut w = arrow_ipc::writer::FileWriter::try_new(
            fs::File::create(path).expect("create"),
            &batch.schema(),
        )
        .expect("writer");
        w.write(&batch).expect("write");
        w.finish().expect("finish");
    };
    let tmp = tempfile::tempdir().expect("tempdir");
    let log = log_copy(tmp.path());
    let p = log.join("calibration/intrinsics.feather");
    let names: ArrayRef = Arc::new(StringArray::from(vec!["ring_front_center"]));
    let text: ArrayRef = Arc::new(StringArray::from(vec!["1773.5"]));
    write(&p, vec![("sensor_name", names.clone()), ("fx_px", text)]);
    refused(
        tmp.path(),
        &log,
        &["intrinsics.feather", "fx_px", "expected a number"],
    );
    write(&p, vec![("sensor_name", names)]);
    refused(
        tmp.path(),
        &log,
        &["intrinsics.feather", "no column \"fx_px\""],
    );
}

#[test]
fn jpeg_that_is_not_one() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let log = log_copy(tmp.path());
    let cam = log.join("sensors/cameras/ring_side_left");
    let victim = fs::read_dir(&cam)
        .expect("dir")
        .map(|e| e.expect("entry").path())
        .max()
        .expect("an image");
    fs::write(&victim, b"GIF89a not a jpeg").expect("write");
    let name = victim
        .file_name()
        .and_then(|n| n.to_str())
        .expect("name")
        .to_string();
    refused(tmp.path(), &log, &[&name, "not a JPEG"]);
}

#[test]
fn jpeg_of_the_wrong_size() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let log = log_copy(tmp.path());
    let cam = log.join("sensors/cameras");
    let portrait = fs::read_dir(cam.join("ring_front_center"))
        .expect("dir")
        .map(|e| e.expect("entry").path())
        .min()
        .expect("image");
    let landscape = fs::read_dir(cam.join("ring_front_left"))
        .expect("dir")
        .map(|e| e.expect("entry").path())
        .min()
        .expect("image");
    fs::copy(&landscape, &portrait).expect("copy");
    refused(tmp.path(), &log, &["ring_front_center", "64×48", "48×64"]);
}

#[test]
fn unknown_city_code() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let log = log_copy(tmp.path());
    let map = log.join("map");
    let from = map.join(format!("log_map_archive_{LOG_ID}____PIT_city_00000.json"));
    let to = map.join(format!("log_map_archive_{LOG_ID}____XYZ_city_00000.json"));
    fs::rename(from, to).expect("rename");
    refused(tmp.path(), &log, &["XYZ", "unknown city code", "PIT"]);
}

#[test]
fn empty_log_and_existing_output() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let log = tmp.path().join("empty-log");
    fs::create_dir(&log).expect("mkdir");
    refused(tmp.path(), &log, &["intrinsics.feather"]);
    let out = tmp.path().join("exists");
    fs::create_dir(&out).expect("mkdir");
    let err = argoverse2::convert(&fixture(), &out, None, 0.5, |_, _| {}).expect_err("exists");
    assert!(err.to_string().contains("already exists"), "{err}");
    let err = argoverse2::convert(&fixture(), &tmp.path().join("o"), None, 0.0, |_, _| {})
        .expect_err("period 0");
    assert!(err.to_string().contains("--period"), "{err}");
}
