use std::path::{Path, PathBuf};

use std::sync::Arc;

use genmapping_msgs::builtin_interfaces::Time;
use genmapping_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus};
use genmapping_msgs::geometry_msgs::TransformStamped;
use genmapping_msgs::sensor_msgs::NavSatStatus;
use genmapping_msgs::std_msgs::Header;

use super::*;
use crate::geometry::transform_from_isometry;

const MS: i64 = 1_000_000;
const T0: i64 = 1_700_000_000_000_000_000;

fn rig_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../params/rigs/nuscenes.yaml")
}

fn rig() -> Rig {
    let rig = Rig::load(&rig_path()).unwrap();
    rig.resized(&vec![(64, 36); rig.cameras.len()]).unwrap()
}

fn params() -> NodeParams {
    NodeParams {
        cameras: rig()
            .cameras
            .iter()
            .map(|c| c.model.name.to_lowercase())
            .collect(),
        ..NodeParams::default()
    }
}

fn ingest(p: &NodeParams) -> Ingest {
    let topics = p
        .cameras
        .iter()
        .map(|c| (p.image_topic(c), p.camera_info_topic(c)))
        .collect();
    Ingest::new(p, topics)
}

fn infos() -> Vec<CameraInfo> {
    rig()
        .cameras
        .iter()
        .map(|c| c.model.to_camera_info())
        .collect()
}

fn tf_static() -> TFMessage {
    TFMessage {
        transforms: rig()
            .cameras
            .iter()
            .map(|c| TransformStamped {
                header: Header {
                    stamp: Time::from_nanos(T0),
                    frame_id: "base_link".into(),
                },
                child_frame_id: c.model.frame_id.clone(),
                transform: transform_from_isometry(&c.base_link_from_camera),
            })
            .collect(),
    }
}

fn image(stamp: i64, w: u32, h: u32) -> Image {
    Image {
        header: Header {
            stamp: Time::from_nanos(stamp),
            frame_id: String::new(),
        },
        height: h,
        width: w,
        encoding: "bgr8".into(),
        is_bigendian: 0,
        step: w * 3,
        data: vec![100; (w * h * 3) as usize],
    }
}

/// Sends one image per camera at `stamp` (skipping `skip`) and returns the frames made.
fn round(ing: &mut Ingest, stamp: i64, skip: &[usize]) -> Vec<Job> {
    let now = Instant::now();
    (0..ing.cameras().len())
        .filter(|i| !skip.contains(i))
        .flat_map(|i| {
            ing.image_msg(i, ImageMsg::Raw(&image(stamp + i as i64 * MS, 64, 36)), now)
                .unwrap()
        })
        .collect()
}

fn calibrated() -> Ingest {
    let p = params();
    let mut ing = ingest(&p);
    let now = Instant::now();
    for (i, info) in infos().iter().enumerate() {
        ing.camera_info(i, info, now).unwrap();
    }
    assert!(ing.tf(&tf_static(), true).is_empty());
    ing
}

fn status<'a>(d: &'a DiagnosticArray, suffix: &str) -> &'a DiagnosticStatus {
    d.status
        .iter()
        .find(|s| s.name.ends_with(suffix))
        .unwrap_or_else(|| panic!("no status {suffix} in {d:?}"))
}

#[test]
fn a_full_set_becomes_a_calibrated_frame() {
    let mut ing = calibrated();
    let jobs = round(&mut ing, T0, &[]);
    assert_eq!(jobs.len(), 1);
    let job = &jobs[0];
    assert_eq!(job.stamp_ns, T0 + 5 * MS);
    assert_eq!(job.rig.cameras.len(), 6);
    assert!(job.missing.is_empty());
    // The rig is the one the calibration describes, at the images' size.
    for (got, want) in job.rig.cameras.iter().zip(&rig().cameras) {
        assert_eq!(got.model.frame_id, want.model.frame_id);
        assert!(
            (got.base_link_from_camera.translation.vector
                - want.base_link_from_camera.translation.vector)
                .norm()
                < 1e-9
        );
        assert_eq!((got.model.width, got.model.height), (64, 36));
    }
    // bgr8 was converted.
    assert_eq!(job.images[0].as_ref().unwrap().data.len(), 64 * 36 * 3);
    assert!(
        ing.cameras()
            .iter()
            .all(|c| c.calibration == Calibration::Tf)
    );
    // No heading TF, no GPS: no heading.
    assert_eq!((job.yaw, job.heading_source), (None, HeadingSource::None));
    let d = ing.diagnostics(
        "n",
        Time::default(),
        Instant::now(),
        &WorkerStatus::default(),
    );
    assert_eq!(status(&d, "camera cam_front").level, DiagnosticStatus::OK);
    assert_eq!(status(&d, "gps").level, DiagnosticStatus::WARN);
}

#[test]
fn without_tf_the_node_waits_and_says_so_then_uses_the_rig_file() {
    let p = params();
    let mut ing = ingest(&p);
    let now = Instant::now();
    for (i, info) in infos().iter().enumerate() {
        ing.camera_info(i, info, now).unwrap();
    }
    assert!(round(&mut ing, T0, &[]).is_empty());
    let d = ing.diagnostics("n", Time::default(), now, &WorkerStatus::default());
    let cam = status(&d, "camera cam_front");
    assert_eq!(cam.level, DiagnosticStatus::WARN);
    assert!(
        cam.message.contains("waiting for TF base_link → "),
        "{}",
        cam.message
    );
    assert!(
        cam.message.contains("no rig file configured"),
        "{}",
        cam.message
    );
    assert!(
        status(&d, ": tf")
            .message
            .contains("waiting for extrinsics")
    );

    let mut p = params();
    p.rig_file = Some(rig_path());
    let mut ing = ingest(&p);
    for (i, info) in infos().iter().enumerate() {
        ing.camera_info(i, info, now).unwrap();
    }
    let jobs = round(&mut ing, T0, &[]);
    assert_eq!(jobs.len(), 1);
    assert_eq!(ing.cameras()[0].calibration, Calibration::RigFile);
    let d = ing.diagnostics("n", Time::default(), now, &WorkerStatus::default());
    assert!(status(&d, "camera cam_front").message.contains("rig file"));
}

#[test]
fn malformed_messages_are_rejected_naming_topic_and_reason() {
    let mut ing = calibrated();
    let now = Instant::now();
    let mut bad = image(T0, 64, 36);
    bad.encoding = "yuv422".into();
    let e = ing.image_msg(1, ImageMsg::Raw(&bad), now).unwrap_err();
    assert!(
        e.contains("/cam_front/image_raw") && e.contains("yuv422"),
        "{e}"
    );
    let mut short = image(T0, 64, 36);
    short.data.truncate(100);
    let e = ing.image_msg(1, ImageMsg::Raw(&short), now).unwrap_err();
    assert!(e.contains("step"), "{e}");
    let mut info = infos()[2].clone();
    info.k[0] = f64::NAN;
    let e = ing.camera_info(2, &info, now).unwrap_err();
    assert!(
        e.contains("/cam_front_right/camera_info") && e.contains("not finite"),
        "{e}"
    );
    // The earlier good calibration stays; frames still come.
    assert_eq!(round(&mut ing, T0 + 500 * MS, &[]).len(), 1);
    let d = ing.diagnostics("n", Time::default(), now, &WorkerStatus::default());
    let front = status(&d, "camera cam_front");
    assert_eq!(front.level, DiagnosticStatus::WARN);
    assert!(
        front.message.contains("rejected /cam_front/image_raw"),
        "{}",
        front.message
    );
    assert_eq!(ing.cameras()[1].rejected, 2);
    assert!(
        status(&d, "camera cam_front_right")
            .message
            .contains("not finite")
    );
    // Bad transforms are rejected with the topic.
    let mut tf = tf_static();
    tf.transforms[0].transform.translation.x = f64::INFINITY;
    let errors = ing.tf(&tf, false);
    assert_eq!(errors.len(), 1);
    assert!(errors[0].starts_with("rejected /tf:"), "{}", errors[0]);
}

#[test]
fn a_camera_that_stops_is_left_out_after_the_timeout() {
    let mut ing = calibrated();
    let mut jobs = Vec::new();
    // 2 Hz for 5 s; camera 4 stops after 1 s (timeout 3 s).
    for k in 0..10 {
        let skip: &[usize] = if k >= 2 { &[4] } else { &[] };
        jobs.extend(round(&mut ing, T0 + k * 500 * MS, skip));
    }
    assert!(jobs[..2].iter().all(|j| j.missing.is_empty()));
    let without: Vec<_> = jobs.iter().filter(|j| j.missing == ["cam_back"]).collect();
    assert!(
        !without.is_empty(),
        "{:?}",
        jobs.iter().map(|j| &j.missing).collect::<Vec<_>>()
    );
    assert_eq!(without[0].rig.cameras.len(), 5);
    let d = ing.diagnostics(
        "n",
        Time::default(),
        Instant::now(),
        &WorkerStatus::default(),
    );
    let back = status(&d, "camera cam_back");
    assert_eq!(back.level, DiagnosticStatus::WARN);
    assert!(back.message.contains("missing"), "{}", back.message);
    assert!(status(&d, "model").message.contains("without cam_back"));
}

#[test]
fn gps_fix_loss_and_heading_sources() {
    let mut ing = calibrated();
    let now = Instant::now();
    let fix = |lat: f64, status: i8| NavSatFix {
        latitude: lat,
        longitude: 25.0,
        status: NavSatStatus { status, service: 1 },
        ..NavSatFix::default()
    };
    ing.fix(&fix(60.0, 0), now);
    ing.fix(&fix(60.0001, 0), now); // ~11 m north
    let job = round(&mut ing, T0, &[]).pop().unwrap();
    assert_eq!(job.heading_source, HeadingSource::GpsCourse);
    assert!((job.yaw.unwrap() - std::f64::consts::FRAC_PI_2).abs() < 1e-2);
    assert!(job.fix.is_some());
    ing.fix(&fix(60.0002, NavSatStatus::STATUS_NO_FIX), now);
    let job = round(&mut ing, T0 + 500 * MS, &[]).pop().unwrap();
    assert!(job.fix.is_none());
    let d = ing.diagnostics("n", Time::default(), now, &WorkerStatus::default());
    let gps = status(&d, "gps");
    assert_eq!(gps.level, DiagnosticStatus::WARN);
    assert!(gps.message.contains("no fix"), "{}", gps.message);
    // A map → base_link transform wins over the course.
    let mut t = tf_static().transforms[0].clone();
    t.header.frame_id = "map".into();
    t.child_frame_id = "base_link".into();
    t.header.stamp = Time::from_nanos(T0 + 900 * MS);
    let yaw = 0.4f64;
    t.transform.rotation = genmapping_msgs::geometry_msgs::Quaternion {
        x: 0.0,
        y: 0.0,
        z: (yaw / 2.0).sin(),
        w: (yaw / 2.0).cos(),
    };
    assert!(
        ing.tf(
            &TFMessage {
                transforms: vec![t]
            },
            false
        )
        .is_empty()
    );
    // The images are 100 ms younger than the newest /tf sample: still taken from TF.
    let job = round(&mut ing, T0 + 1000 * MS, &[]).pop().unwrap();
    assert_eq!(job.heading_source, HeadingSource::Tf);
    assert!((job.yaw.unwrap() - yaw).abs() < 1e-9);
}

#[test]
fn recalibration_changes_the_next_frame_rig() {
    let mut ing = calibrated();
    let first = round(&mut ing, T0, &[]).pop().unwrap();
    let mut tf = tf_static();
    tf.transforms.truncate(1);
    tf.transforms[0].transform.translation.z += 0.5;
    assert!(ing.tf(&tf, true).is_empty());
    let second = round(&mut ing, T0 + 500 * MS, &[]).pop().unwrap();
    let dz = second.rig.cameras[0].base_link_from_camera.translation.z
        - first.rig.cameras[0].base_link_from_camera.translation.z;
    assert!((dz - 0.5).abs() < 1e-9);
    assert_eq!(second.rig.cameras[1], first.rig.cameras[1]);
}

#[test]
fn a_republished_camera_info_keeps_its_model_and_a_changed_one_replaces_it() {
    let mut ing = calibrated();
    let now = Instant::now();
    let first = round(&mut ing, T0, &[]).pop().unwrap();
    // The same calibration with a new stamp, as drivers send it with every image.
    let mut again = infos()[0].clone();
    again.header.stamp = Time::from_nanos(T0 + 400 * MS);
    ing.camera_info(0, &again, now).unwrap();
    assert_eq!(
        ing.cameras()[0].info().unwrap().header.stamp,
        again.header.stamp
    );
    let second = round(&mut ing, T0 + 500 * MS, &[]).pop().unwrap();
    assert_eq!(second.rig.cameras[0].model, first.rig.cameras[0].model);
    // A new focal length reaches the next frame's camera.
    let mut zoomed = again.clone();
    zoomed.k[0] *= 2.0;
    zoomed.k[4] *= 2.0;
    ing.camera_info(0, &zoomed, now).unwrap();
    let third = round(&mut ing, T0 + 1000 * MS, &[]).pop().unwrap();
    let (fx0, fx1) = (first.rig.cameras[0].model.fx, third.rig.cameras[0].model.fx);
    assert!((fx1 - 2.0 * fx0).abs() < 1e-9, "fx {fx0} → {fx1}");
    // An unusable one is refused and the last good one stays.
    let mut broken = zoomed.clone();
    broken.k = [0.0; 9];
    broken.p = [0.0; 12];
    assert!(ing.camera_info(0, &broken, now).is_err());
    let fourth = round(&mut ing, T0 + 1500 * MS, &[]).pop().unwrap();
    assert_eq!(fourth.rig.cameras[0].model, third.rig.cameras[0].model);
}

/// Focal length, px, at which a cell at the default grid's far corner (hypot(30, 15) m away,
/// 0.15 m cells) spans `per_cell` pixels.
fn far_corner_focal_px(per_cell: f64) -> f64 {
    30f64.hypot(15.0) / 0.15 * per_cell
}

#[test]
fn jpegs_decode_only_as_finely_as_the_grid_needs_and_the_calibration_follows() {
    // The native nuScenes calibration (1600×900, fx ≈ 1266) on the default grid: the far
    // corner is hypot(30, 15) = 33.5 m away in 0.15 m cells, so `ipm.decode_pixels_per_cell`
    // px per cell there take 224 px of focal length per pixel per cell. At the default 2 px,
    // 1600 · 447 / 1266 = 566 columns: the front camera's JPEG decodes at 1/2 (800 × 450); at
    // 1 px, 283 columns, 1/4 (400 × 225).
    let native = Rig::load(&rig_path()).unwrap();
    let img = image::RgbImage::from_pixel(1600, 900, image::Rgb([90, 90, 90]));
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Jpeg,
    )
    .unwrap();
    assert_eq!(params().ipm.decode_pixels_per_cell, 2.0, "the default");
    for (per_cell, front_scale, expect_front) in [(2.0, 0.5, 5), (1.0, 0.25, 5), (8.0, 1.0, 6)] {
        let mut p = params();
        p.ipm.decode_pixels_per_cell = per_cell;
        let mut ing = ingest(&p);
        let now = Instant::now();
        for (i, c) in native.cameras.iter().enumerate() {
            ing.camera_info(i, &c.model.to_camera_info(), now).unwrap();
        }
        assert!(ing.tf(&tf_static(), true).is_empty());
        let fx = native.cameras[0].model.fx;
        let want = (1600.0 * far_corner_focal_px(per_cell) / fx).ceil() as u32;
        assert_eq!(
            ing.decode_width(0),
            Some(want.min(1600)),
            "{per_cell} px per cell"
        );

        let mut jobs = Vec::new();
        for i in 0..native.cameras.len() {
            let msg = CompressedImage {
                header: Header {
                    stamp: Time::from_nanos(T0 + i as i64 * MS),
                    frame_id: String::new(),
                },
                format: "jpeg".into(),
                data: bytes.clone(),
            };
            jobs.extend(ing.image_msg(i, ImageMsg::Compressed(&msg), now).unwrap());
        }
        assert_eq!(jobs.len(), 1);
        let job = &jobs[0];
        let mut at_front_scale = 0;
        for ((cam, img), c) in job.rig.cameras.iter().zip(&job.images).zip(&native.cameras) {
            // The smallest of 1/8, 1/4, 1/2, 1 that keeps the focal length (the wide back
            // camera, fx ≈ 800, needs twice the narrow ones' scale).
            let need = far_corner_focal_px(per_cell) / c.model.fx;
            let scale = [0.125, 0.25, 0.5, 1.0]
                .into_iter()
                .find(|s| *s >= need - 1e-3)
                .unwrap_or(1.0);
            at_front_scale += usize::from(scale == front_scale);
            let img = img.as_ref().unwrap();
            let size = ((1600.0 * scale) as u32, (900.0 * scale).ceil() as u32);
            assert_eq!(
                (img.width, img.height),
                size,
                "{} at {per_cell}",
                c.model.name
            );
            assert_eq!((cam.model.width, cam.model.height), size);
            assert!(
                (cam.model.fx - c.model.fx * scale).abs() < 1e-6,
                "fx {}",
                cam.model.fx
            );
        }
        assert_eq!(
            at_front_scale, expect_front,
            "cameras decoded at {front_scale} with {per_cell} px per cell"
        );
        // Without calibration there is nothing to go by: full size.
        assert_eq!(ingest(&p).decode_width(0), None);
    }
}

#[test]
fn a_decode_change_applies_while_running_and_a_grid_change_waits_for_the_restart() {
    let native = Rig::load(&rig_path()).unwrap();
    let p = params();
    let mut ing = ingest(&p);
    let now = Instant::now();
    for (i, c) in native.cameras.iter().enumerate() {
        ing.camera_info(i, &c.model.to_camera_info(), now).unwrap();
    }
    let width = |per_cell: f64| {
        (1600.0 * far_corner_focal_px(per_cell) / native.cameras[0].model.fx).ceil() as u32
    };
    assert_eq!(ing.decode_width(0), Some(width(2.0)));
    let mut coarse = p.clone();
    coarse.ipm.decode_pixels_per_cell = 1.0;
    ing.update_params(&coarse);
    assert_eq!(ing.decode_width(0), Some(width(1.0)));
    // Coarser cells would need fewer pixels, but the grid mapped is still the 0.15 m one.
    let mut regridded = p.clone();
    regridded.grid.resolution = 0.3;
    ing.update_params(&regridded);
    assert_eq!(ing.decode_width(0), Some(width(2.0)));
}

/// `/tf` map → base_link at `stamp` with heading `yaw`.
fn heading_tf(stamp: i64, yaw: f64) -> TFMessage {
    let mut t = tf_static().transforms[0].clone();
    t.header.frame_id = "map".into();
    t.child_frame_id = "base_link".into();
    t.header.stamp = Time::from_nanos(stamp);
    t.transform.rotation = genmapping_msgs::geometry_msgs::Quaternion {
        x: 0.0,
        y: 0.0,
        z: (yaw / 2.0).sin(),
        w: (yaw / 2.0).cos(),
    };
    TFMessage {
        transforms: vec![t],
    }
}

#[test]
fn with_an_osm_source_a_frame_waits_up_to_the_slop_for_its_heading() {
    let mut p = params();
    p.osm.map_file = Some("params/osm/helsinki.osm.pbf".into());
    // A wide slop, so that a slow machine does not end a wait the test expects to go on.
    p.sync.slop = 1.0;
    let mut ing = ingest(&p);
    let now = Instant::now();
    for (i, info) in infos().iter().enumerate() {
        ing.camera_info(i, info, now).unwrap();
    }
    assert!(ing.tf(&tf_static(), true).is_empty());
    let fix = NavSatFix {
        latitude: 60.17,
        longitude: 24.94,
        status: NavSatStatus {
            status: NavSatStatus::STATUS_FIX,
            service: 1,
        },
        ..NavSatFix::default()
    };
    ing.fix(&fix, now);
    // The set completes before its heading: it waits.
    assert!(round(&mut ing, T0, &[]).is_empty());
    assert!(ing.poll(Instant::now()).is_none());
    // The transform of its stamp arrives just after the images.
    assert!(ing.tf(&heading_tf(T0, 0.3), false).is_empty());
    let job = ing
        .poll(Instant::now())
        .expect("the frame, now with its heading");
    let second = |j: &Job| (j.stamp_ns - T0) / (1000 * MS);
    assert_eq!(second(&job), 0);
    assert_eq!(job.heading_source, HeadingSource::Tf);
    assert!((job.yaw.unwrap() - 0.3).abs() < 1e-9);
    assert!(job.fix.is_some());

    // A heading that never comes: the frame goes out once the slop is over, without it.
    let mut late = ingest(&p);
    for (i, info) in infos().iter().enumerate() {
        late.camera_info(i, info, now).unwrap();
    }
    assert!(late.tf(&tf_static(), true).is_empty());
    assert!(round(&mut late, T0, &[]).is_empty());
    let slop = p.sync.slop_duration();
    assert!(late.poll(Instant::now() + slop / 2).is_none());
    let job = late
        .poll(Instant::now() + slop + Duration::from_millis(10))
        .expect("released after the slop");
    assert_eq!(job.yaw, None);
    // The next set ends the wait of one still waiting, in stamp order.
    assert!(round(&mut late, T0 + 2000 * MS, &[]).is_empty());
    let jobs = round(&mut late, T0 + 4000 * MS, &[]);
    assert_eq!(jobs.iter().map(second).collect::<Vec<_>>(), [2]);
    assert_eq!(late.flush().as_ref().map(second), Some(4));

    // Without an OSM source nothing waits.
    let mut plain = calibrated();
    assert_eq!(round(&mut plain, T0, &[]).len(), 1);
}

#[test]
fn the_osm_diagnostics_name_each_tile_source_and_its_failures() {
    use crate::osm::{OsmPriorConfig, TileManager, TileSourceConfig};
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("tiles");
    let tile = crate::osm::TileId::containing(crate::osm::LatLon::new(60.17, 24.94), 15);
    let bad = dir.join(format!("15/{}/{}.osm", tile.x, tile.y));
    std::fs::create_dir_all(bad.parent().unwrap()).unwrap();
    std::fs::write(&bad, "<html>not OSM</html>").unwrap();
    let m = Arc::new(
        TileManager::new(
            TileSourceConfig {
                tile_dir: Some(dir.clone()),
                cache_dir: Some(tmp.path().join("cache")),
                ..TileSourceConfig::default()
            },
            OsmPriorConfig::default(),
        )
        .unwrap(),
    );
    assert!(m.wait_for(&[tile], Duration::from_secs(10)));
    let worker = WorkerStatus {
        osm_loaded: true,
        frames: 1,
        prior: Some(crate::pipeline::PriorState::Used {
            road_cells: 0,
            ways_near: 0,
            coverage: crate::osm::Coverage::Partial {
                missing_tiles: 1,
                tiles: 1,
            },
        }),
        tiles: Some(Arc::clone(&m)),
        ..WorkerStatus::default()
    };
    let ing = ingest(&params());
    let d = ing.diagnostics("n", Time::default(), Instant::now(), &worker);
    let osm = status(&d, "osm");
    assert_eq!(osm.level, DiagnosticStatus::WARN);
    let value = |s: &DiagnosticStatus, k: &str| {
        s.values
            .iter()
            .find(|kv| kv.key == k)
            .map(|kv| kv.value.clone())
            .unwrap_or_default()
    };
    assert_eq!(value(osm, "prior"), "partial");
    assert_eq!(value(osm, "tiles_failed"), "1");
    let folder = status(&d, "osm tile folder");
    assert_eq!(folder.level, DiagnosticStatus::WARN);
    assert_eq!(value(folder, "failures"), "1");
    assert!(
        folder.message.contains(&bad.display().to_string()),
        "{}",
        folder.message
    );
    let cache = status(&d, "osm cache");
    assert_eq!(cache.level, DiagnosticStatus::OK);
    assert_eq!(value(cache, "cache_bytes"), "0");
    assert!(d.status.iter().all(|s| s.name != "n: osm overpass"));
}

#[test]
fn an_image_that_its_camera_info_does_not_describe_leaves_the_camera_out_by_name() {
    let mut ing = calibrated();
    let now = Instant::now();
    let mut jobs = Vec::new();
    for i in 0..ing.cameras().len() {
        // camera_info says 64×36; camera 0 sends 50×36 (another camera's resolution, say).
        let (w, h) = if i == 0 { (50, 36) } else { (64, 36) };
        jobs.extend(
            ing.image_msg(i, ImageMsg::Raw(&image(T0 + i as i64 * MS, w, h)), now)
                .unwrap(),
        );
    }
    assert_eq!(jobs.len(), 1);
    assert_eq!(jobs[0].missing, [ing.cameras()[0].name.clone()]);
    assert_eq!(jobs[0].rig.cameras.len(), ing.cameras().len() - 1);
    let d = ing.diagnostics("n", Time::default(), now, &WorkerStatus::default());
    let s = status(&d, &format!("camera {}", ing.cameras()[0].name));
    assert_eq!(s.level, DiagnosticStatus::WARN);
    assert!(
        s.message.contains("50×36") && s.message.contains("64×36"),
        "{}",
        s.message
    );
    // Back at the size its camera_info describes, the camera is back in the frame.
    let jobs = round(&mut ing, T0 + 500 * MS, &[]);
    assert!(jobs[0].missing.is_empty());
}

#[test]
fn an_image_above_the_pixel_parameter_is_refused_naming_the_cap() {
    let mut p = params();
    p.limits.max_image_pixels = 2000;
    let mut ing = ingest(&p);
    let now = Instant::now();
    for (i, info) in infos().iter().enumerate() {
        ing.camera_info(i, info, now).unwrap();
    }
    // 64 × 36 = 2304 pixels.
    let e = ing
        .image_msg(0, ImageMsg::Raw(&image(T0, 64, 36)), now)
        .unwrap_err();
    assert!(e.contains("2000") && e.contains("64"), "{e}");
    assert_eq!(ing.cameras()[0].rejected, 1);
}
