//! `genmapping nuscenes` on real nuScenes frames (four key frames of scene-0523, copied into
//! `tests/data/nuscenes-scene-0523` with their attribution): the dataset it writes, the ground
//! truth's alignment with the real images, a map expansion written by hand, the bag through
//! `genmapping replay`, and bad input.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common;

use genmapping::classes::ElementClass;
use genmapping::grid::BevGrid;
use genmapping::ipm::IpmLut;
use genmapping::real::nuscenes;
use genmapping::real::{GT_UNLABELLED, RealError};
use genmapping::sim::Dataset;

const SCENE: &str = "scene-0523";
const VERSION: &str = "v1.0-trainval";

fn fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/nuscenes-scene-0523")
}

/// A writable copy of the fixture's tables, with its images and maps linked (or copied when
/// `copy_samples`).
fn dataroot_copy(dir: &Path, copy_samples: bool) -> PathBuf {
    let root = dir.join("nuscenes");
    fs::create_dir_all(root.join(VERSION)).unwrap();
    for e in fs::read_dir(fixture().join(VERSION)).unwrap() {
        let e = e.unwrap();
        fs::copy(e.path(), root.join(VERSION).join(e.file_name())).unwrap();
    }
    if copy_samples {
        for cam in fs::read_dir(fixture().join("samples")).unwrap() {
            let cam = cam.unwrap();
            let dst = root.join("samples").join(cam.file_name());
            fs::create_dir_all(&dst).unwrap();
            for f in fs::read_dir(cam.path()).unwrap() {
                let f = f.unwrap();
                fs::copy(f.path(), dst.join(f.file_name())).unwrap();
            }
        }
    } else {
        std::os::unix::fs::symlink(fixture().join("samples"), root.join("samples")).unwrap();
    }
    fs::create_dir_all(root.join("maps")).unwrap();
    for e in fs::read_dir(fixture().join("maps")).unwrap() {
        let e = e.unwrap();
        if e.path().is_file() {
            std::os::unix::fs::symlink(e.path(), root.join("maps").join(e.file_name())).unwrap();
        }
    }
    root
}

fn convert(root: &Path, out: &Path, bag: Option<&Path>) -> Result<(), RealError> {
    nuscenes::convert(root, VERSION, &[SCENE.to_string()], out, bag, |_, _, _| {}).map(|_| ())
}

fn count(gt: &[u8], v: u8) -> usize {
    gt.iter().filter(|&&c| c == v).count()
}

#[test]
fn the_fixture_scene_converts_with_boundary_ground_truth_and_the_original_jpegs() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("ds");
    let done = nuscenes::convert(
        &fixture(),
        VERSION,
        &[SCENE.into()],
        &out,
        None,
        |_, _, _| {},
    )
    .unwrap();
    // The user is told which truth the scores rest on: this raster's drivable area takes in
    // sidewalks, so its outline is not everywhere the kerb.
    assert_eq!(done.len(), 1);
    let truth = &done[0].truth;
    assert!(
        truth.contains("semantic-prior raster")
            && truth.contains("36092f0b03a857c6a3403e25b4b7aab3.png")
            && truth.contains("sidewalks"),
        "{truth}"
    );
    let ds = Dataset::open(&out).unwrap();
    assert_eq!(ds.len(), 4);
    assert_eq!(
        ds.labelled(),
        [false, false, true],
        "the raster labels boundary only"
    );
    let m = ds.manifest();
    assert_eq!(m.version, 2);
    let prov = m.provenance.as_ref().unwrap();
    assert_eq!(prov.scene, SCENE);
    assert!(prov.licence.contains("CC BY-NC-SA"), "{}", prov.licence);
    assert!(ds.osm_path().is_none());
    let names: Vec<&str> = m.cameras.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, nuscenes::CAMERAS);
    let mut stamps = Vec::new();
    for k in 0..ds.len() {
        let f = ds.load(k).unwrap();
        stamps.push(f.meta.stamp_ns.unwrap());
        let cam_stamps = f.meta.camera_stamps_ns.clone().unwrap();
        // The frame's stamp is its newest camera's, as the node's synchroniser gives it.
        assert_eq!(f.meta.stamp_ns, cam_stamps.iter().copied().max());
        let spread = cam_stamps.iter().max().unwrap() - cam_stamps.iter().min().unwrap();
        assert!(spread > 10_000_000 && spread < 100_000_000, "{spread} ns");
        for (img, cam) in f.frame.images.iter().zip(&f.rig.cameras) {
            assert_eq!((img.width, img.height), (1600, 900));
            assert_eq!(cam.model.width, 1600);
        }
        let gt = &f.frame.gt;
        let boundary = count(gt, 3);
        assert!(boundary > 500, "frame {k}: {boundary} boundary cells");
        assert_eq!(
            count(gt, 1) + count(gt, 2),
            0,
            "no divider or crossing labels"
        );
        assert_eq!(
            count(gt, GT_UNLABELLED),
            0,
            "the raster covers the whole grid here"
        );
        assert!(
            f.frame
                .elements
                .iter()
                .all(|e| e.class == ElementClass::Boundary)
        );
        // The drivable area is the raster's, and the boundary is drawn along its outline:
        // every boundary cell has a cell within 3 of it where drivability changes.
        let d = &f.frame.drivable;
        assert_eq!(d.len(), gt.len(), "frame {k}: drivable.png");
        assert!(
            d.iter().all(|&v| v <= 1),
            "the raster covers the whole grid"
        );
        let on = count(d, 1);
        assert!(
            on > 1000 && on < d.len() - 1000,
            "frame {k}: {on} drivable cells"
        );
        let g = ds.grid().unwrap();
        let on_line: Vec<bool> = gt.iter().map(|&v| v == 3).collect();
        let edges = common::drivable_edges(&g, d);
        // Fewer than one boundary cell in 50 is off the outline.
        let near = common::share_near(&g, &on_line, &edges, 3);
        assert!(
            near > 0.98,
            "frame {k}: {near:.3} of the {boundary} boundary cells are on the drivable outline"
        );
    }
    assert!(
        stamps.windows(2).all(|w| w[1] - w[0] > 4_000_000_000),
        "{stamps:?}"
    );
    // The images are the source's bytes, not re-encoded.
    let f0 = ds.manifest().frames[0].dir.clone();
    let ours = fs::read(out.join(&f0).join("images/CAM_FRONT.jpg")).unwrap();
    let cam_front: Vec<PathBuf> = fs::read_dir(fixture().join("samples/CAM_FRONT"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert!(cam_front.iter().any(|p| fs::read(p).unwrap() == ours));
}

#[test]
fn each_camera_is_placed_where_the_car_was_at_its_exposure() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("ds");
    convert(&fixture(), &out, None).unwrap();
    let ds = Dataset::open(&out).unwrap();
    let mounted = ds.rig();
    for k in 0..ds.len() {
        let f = ds.load(k).unwrap();
        let stamps = f.meta.camera_stamps_ns.unwrap();
        let newest = *stamps.iter().max().unwrap();
        for (i, (moved, cam)) in f.rig.cameras.iter().zip(&mounted.cameras).enumerate() {
            let d = (moved.base_link_from_camera.translation.vector
                - cam.base_link_from_camera.translation.vector)
                .norm();
            let dt = (newest - stamps[i]) as f64 * 1e-9;
            if stamps[i] == newest {
                assert!(d < 1e-9, "the newest camera stays as mounted ({d} m)");
            } else {
                // The car drives at a few metres per second in this scene: an earlier exposure
                // sits behind, by roughly speed × dt (between 0.5 and 15 m/s).
                assert!(
                    d > 0.5 * dt && d < 15.0 * dt,
                    "camera {i}: {d} m over {dt} s"
                );
            }
        }
    }
}

/// Mean grey-level contrast of the IPM image across the boundary polylines `offset` metres
/// along their normals: for points every 0.3 m within `reach` of the ego, |I(p + 0.6 n) −
/// I(p − 0.6 n)| where both sides are seen. A curb or road edge separates asphalt from
/// pavement, so the true boundary has more contrast across it than the same lines moved away.
fn contrast_across(
    elements: &[genmapping::sim::MapElement],
    grey: &[f32],
    seen: &[bool],
    grid: &BevGrid,
    offset: f64,
    reach: f64,
) -> (f64, usize) {
    let g = |x: f64, y: f64| -> Option<f32> {
        let (r, c) = grid.cell_of(x, y)?;
        let i = r * grid.cols + c;
        seen[i].then_some(grey[i])
    };
    let (mut sum, mut n) = (0.0, 0usize);
    for e in elements
        .iter()
        .filter(|e| e.class == ElementClass::Boundary)
    {
        for w in e.points.windows(2) {
            let (a, b) = (w[0], w[1]);
            let len = (b[0] - a[0]).hypot(b[1] - a[1]);
            if len < 1e-6 {
                continue;
            }
            let (tx, ty) = ((b[0] - a[0]) / len, (b[1] - a[1]) / len);
            let (nx, ny) = (-ty, tx);
            for k in 0..(len / 0.3).ceil() as usize {
                let t = k as f64 * 0.3;
                let (px, py) = (a[0] + tx * t + nx * offset, a[1] + ty * t + ny * offset);
                if px.hypot(py) > reach {
                    continue;
                }
                if let (Some(l), Some(r)) = (
                    g(px + 0.6 * nx, py + 0.6 * ny),
                    g(px - 0.6 * nx, py - 0.6 * ny),
                ) {
                    sum += f64::from((l - r).abs());
                    n += 1;
                }
            }
        }
    }
    (sum / n.max(1) as f64, n)
}

#[test]
fn the_converted_boundary_lies_on_strong_edges_of_the_real_ipm_image() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("ds");
    convert(&fixture(), &out, None).unwrap();
    let ds = Dataset::open(&out).unwrap();
    let grid = ds.grid().unwrap();
    let (mut on, mut off) = (0.0, 0.0);
    for k in 0..ds.len() {
        let f = ds.load(k).unwrap();
        let views = f.frame.views();
        let ipm = IpmLut::build(&f.rig, &grid, 0.0).apply_rgb(&views).unwrap();
        let grey: Vec<f32> = ipm
            .rgb
            .chunks(3)
            .map(|p| (f32::from(p[0]) + f32::from(p[1]) + f32::from(p[2])) / 3.0)
            .collect();
        let seen: Vec<bool> = ipm.count.iter().map(|&c| c > 0).collect();
        // Within 20 m, where the IPM image is sharp enough to show a curb.
        let at = |o: f64| contrast_across(&f.frame.elements, &grey, &seen, &grid, o, 20.0);
        let (here, n) = at(0.0);
        // The control: the same lines 2 m to either side, as a wrong pose, axis or flip
        // would put them.
        let shifted = at(2.0).0.max(at(-2.0).0);
        eprintln!(
            "frame {k}: contrast across the boundary {here:.1} ({n} points), 2 m off {shifted:.1}"
        );
        assert!(n > 100, "frame {k}: only {n} boundary points within 20 m");
        on += here;
        off += shifted;
    }
    assert!(
        on > 1.1 * off,
        "contrast across the boundary {on:.1} vs 2 m beside it {off:.1}: the ground truth is misplaced"
    );
}

/// Writes `maps/expansion/boston-seaport.json` in the devkit's schema: around the ego pose of
/// the first converted frame (`x`, `y`, `yaw`), a road segment 13 m wide from y = −6 to
/// y = 7 in base_link, a lane divider along y = 3, a road divider along y = −2 and a crossing
/// of x ∈ [12, 16], y ∈ [−5, 5].
fn write_expansion(root: &Path, x: f64, y: f64, yaw: f64) {
    let (c, s) = (yaw.cos(), yaw.sin());
    let w = |bx: f64, by: f64| [x + c * bx - s * by, y + s * bx + c * by];
    let mut nodes = Vec::new();
    let mut node = |p: [f64; 2]| {
        let t = format!("n{}", nodes.len());
        nodes.push(serde_json::json!({"token": t, "x": p[0], "y": p[1]}));
        t
    };
    let road: Vec<String> = [(-60.0, -6.0), (60.0, -6.0), (60.0, 7.0), (-60.0, 7.0)]
        .iter()
        .map(|&(a, b)| node(w(a, b)))
        .collect();
    let cross: Vec<String> = [(12.0, -5.0), (16.0, -5.0), (16.0, 5.0), (12.0, 5.0)]
        .iter()
        .map(|&(a, b)| node(w(a, b)))
        .collect();
    let lane_line: Vec<String> = [(-60.0, 3.0), (0.0, 3.0), (60.0, 3.0)]
        .iter()
        .map(|&(a, b)| node(w(a, b)))
        .collect();
    let road_line: Vec<String> = [(-60.0, -2.0), (60.0, -2.0)]
        .iter()
        .map(|&(a, b)| node(w(a, b)))
        .collect();
    let map = serde_json::json!({
        "version": "1.3",
        "polygon": [
            {"token": "p_road", "exterior_node_tokens": road, "holes": []},
            {"token": "p_cross", "exterior_node_tokens": cross, "holes": []},
        ],
        "line": [
            {"token": "l_lane", "node_tokens": lane_line},
            {"token": "l_road", "node_tokens": road_line},
        ],
        "node": nodes,
        "road_segment": [{"token": "rs", "polygon_token": "p_road", "is_intersection": false,
                          "drivable_area_token": ""}],
        "lane": [],
        "ped_crossing": [{"token": "pc", "polygon_token": "p_cross", "road_segment_token": "rs"}],
        "lane_divider": [{"token": "ld", "line_token": "l_lane", "lane_divider_segments": []}],
        "road_divider": [{"token": "rd", "line_token": "l_road", "road_segment_token": "rs"}],
        "walkway": [],
        "stop_line": [],
    });
    let dir = root.join("maps/expansion");
    fs::create_dir_all(&dir).unwrap();
    fs::write(dir.join("boston-seaport.json"), map.to_string()).unwrap();
}

#[test]
fn a_map_expansion_labels_all_three_classes_where_its_elements_lie() {
    let tmp = tempfile::tempdir().unwrap();
    // The ego pose of frame 0, as the raster conversion found it.
    let first = tmp.path().join("first");
    convert(&fixture(), &first, None).unwrap();
    let f0 = Dataset::open(&first).unwrap().load(0).unwrap();
    let p = f0.frame.pose;
    let root = dataroot_copy(tmp.path(), false);
    write_expansion(&root, p.x, p.y, p.yaw);
    let out = tmp.path().join("ds");
    convert(&root, &out, None).unwrap();
    let ds = Dataset::open(&out).unwrap();
    assert_eq!(ds.labelled(), [true; 3]);
    let f = ds.load(0).unwrap();
    assert_eq!(f.frame.pose, p);
    let grid = ds.grid().unwrap();
    let at = |x: f64, y: f64| {
        let (r, c) = grid.cell_of(x, y).unwrap();
        f.frame.gt[r * grid.cols + c]
    };
    // Lines 5 cells (0.75 m) thick: 0.3 m from a line is on it, 1 m is not.
    assert_eq!(at(-20.0, 3.0), 1, "lane divider");
    assert_eq!(at(25.0, 3.3), 1, "lane divider");
    assert_eq!(at(-10.0, -2.0), 1, "road divider");
    assert_eq!(at(-10.0, -3.0), 0);
    assert_eq!(at(0.0, 0.5), 0, "inside the lane");
    assert_eq!(at(14.0, -5.0), 2, "crossing outline");
    assert_eq!(at(12.0, 0.5), 2, "crossing outline");
    assert_eq!(at(14.0, 0.5), 0, "inside the crossing");
    // The crossing's outline over the lane divider: ped_crossing wins over divider.
    assert_eq!(at(12.0, 3.0), 2);
    assert_eq!(at(-5.0, -6.0), 3, "road edge");
    assert_eq!(at(20.0, 7.0), 3, "road edge");
    assert_eq!(at(20.0, 8.5), 0, "off the road");
    assert_eq!(at(20.0, -7.5), 0, "off the road");
    assert_eq!(count(&f.frame.gt, GT_UNLABELLED), 0);
    let classes: std::collections::BTreeSet<&str> =
        f.frame.elements.iter().map(|e| e.class.name()).collect();
    assert_eq!(classes.len(), 3, "{classes:?}");
}

#[test]
fn the_bag_replays_through_the_node_and_scores_only_the_labelled_class() {
    let tmp = tempfile::tempdir().unwrap();
    let (out, bag) = (tmp.path().join("ds"), tmp.path().join("bag"));
    let exe = env!("CARGO_BIN_EXE_genmapping");
    let conv = Command::new(exe)
        .args(["nuscenes", "--dataroot"])
        .arg(fixture())
        .args(["--version", VERSION, "--scene", SCENE, "--out"])
        .arg(&out)
        .arg("--bag")
        .arg(&bag)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&conv.stdout);
    assert!(
        conv.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&conv.stderr)
    );
    assert!(text.contains("4 frames"), "{text}");
    assert!(text.contains("image_transport: compressed"), "{text}");
    let replayed = tmp.path().join("map");
    let rep = Command::new(exe)
        .arg("replay")
        .arg(&bag)
        .arg("--out")
        .arg(&replayed)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&rep.stdout);
    assert!(
        rep.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&rep.stderr)
    );
    assert!(text.contains("ground truth (4 frames)"), "{text}");
    assert!(text.contains("divider n/a"), "{text}");
    assert!(text.contains("ped_crossing n/a"), "{text}");
    assert!(!text.contains("boundary n/a"), "{text}");
    assert!(text.contains("4 frames"), "{text}");
}

#[test]
fn several_scenes_go_to_one_folder_each() {
    let tmp = tempfile::tempdir().unwrap();
    let root = dataroot_copy(tmp.path(), false);
    // Split the fixture's four samples into two scenes of two.
    let dir = root.join(VERSION);
    let read = |n: &str| -> serde_json::Value {
        serde_json::from_str(&fs::read_to_string(dir.join(format!("{n}.json"))).unwrap()).unwrap()
    };
    let mut samples = read("sample");
    let mut scenes = read("scene");
    let mut second = scenes[0].clone();
    second["token"] = "second-scene".into();
    second["name"] = "scene-0523-late".into();
    let rows = samples.as_array_mut().unwrap();
    rows.sort_by_key(|r| r["timestamp"].as_i64().unwrap());
    second["first_sample_token"] = rows[2]["token"].clone();
    for r in &mut rows[2..] {
        r["scene_token"] = "second-scene".into();
    }
    rows[1]["next"] = "".into();
    rows[2]["prev"] = "".into();
    scenes.as_array_mut().unwrap().push(second);
    fs::write(dir.join("sample.json"), samples.to_string()).unwrap();
    fs::write(dir.join("scene.json"), scenes.to_string()).unwrap();
    let (out, bag) = (tmp.path().join("ds"), tmp.path().join("bags"));
    let done = nuscenes::convert(&root, VERSION, &[], &out, Some(&bag), |_, _, _| {}).unwrap();
    let names: Vec<&str> = done.iter().map(|d| d.name.as_str()).collect();
    assert_eq!(
        names,
        [SCENE, "scene-0523-late"],
        "every scene of the tables by default"
    );
    for d in &done {
        assert_eq!(d.frames, 2);
        assert_eq!(d.dataset, out.join(&d.name));
        assert_eq!(Dataset::open(&d.dataset).unwrap().len(), 2);
        let b = genmapping::bag::Bag::open(bag.join(&d.name)).unwrap();
        assert_eq!(b.topic("/gps/fix").unwrap().message_count, 2);
    }
}

/// Runs the conversion on a broken copy of the fixture and returns the error text, checking
/// that nothing was left at the output or beside it.
fn broken(breakage: impl FnOnce(&Path), scene: &str, copy_samples: bool) -> String {
    let tmp = tempfile::tempdir().unwrap();
    let root = dataroot_copy(tmp.path(), copy_samples);
    breakage(&root);
    let (out, bag) = (tmp.path().join("ds"), tmp.path().join("bag"));
    let Err(err) = nuscenes::convert(
        &root,
        VERSION,
        &[scene.to_string()],
        &out,
        Some(&bag),
        |_, _, _| {},
    ) else {
        panic!("the conversion of a broken {scene} succeeded");
    };
    common::assert_nothing_left(&[&out, &bag], &err.to_string());
    err.to_string()
}

#[test]
fn bad_input_gives_a_named_error_and_writes_nothing() {
    let t = broken(
        |r| fs::remove_file(r.join(VERSION).join("ego_pose.json")).unwrap(),
        SCENE,
        false,
    );
    assert!(t.contains("ego_pose") && t.contains("missing"), "{t}");

    let t = broken(
        |r| fs::write(r.join(VERSION).join("sample_data.json"), "[{\"token\": ").unwrap(),
        SCENE,
        false,
    );
    assert!(t.contains("sample_data.json"), "{t}");

    let t = broken(
        |r| {
            let log = r.join(VERSION).join("log.json");
            let text = fs::read_to_string(&log)
                .unwrap()
                .replace("boston-seaport", "atlantis");
            fs::write(log, text).unwrap();
        },
        SCENE,
        false,
    );
    assert!(
        t.contains("atlantis") && t.contains("boston-seaport"),
        "{t}"
    );

    let t = broken(|_| {}, "scene-9999", false);
    assert!(t.contains("scene-9999") && t.contains(SCENE), "{t}");

    let t = broken(
        |r| {
            let dir = r.join("samples/CAM_BACK");
            let first = fs::read_dir(&dir).unwrap().next().unwrap().unwrap().path();
            fs::write(first, b"<html>not a picture</html>").unwrap();
        },
        SCENE,
        true,
    );
    assert!(t.contains("CAM_BACK") && t.contains("not a JPEG"), "{t}");

    let t = broken(
        |r| fs::remove_file(r.join("maps/36092f0b03a857c6a3403e25b4b7aab3.png")).unwrap(),
        SCENE,
        false,
    );
    assert!(t.contains("36092f0b03a857c6a3403e25b4b7aab3.png"), "{t}");
}

/// Compares two bird's-eye panels of `img` drawn like the tools draw them (2×2 pixels a cell,
/// forward up, left on the left), the IPM image with its top-left corner at `ipm` and its
/// tinted copy at `tinted`, cell by cell against `drivable`: the cells whose tint disagrees
/// with the raster, and the cells tinted. With `cross`, the cells under the ego's red cross,
/// which `bev_panel` draws over both panels alike, are left out.
fn tint_against_raster(
    img: &image::RgbImage,
    g: &BevGrid,
    drivable: &[u8],
    ipm: (u32, u32),
    tinted: (u32, u32),
    cross: bool,
) -> (usize, usize) {
    let scale = 2u32;
    let origin = (
        (g.y_max() / g.resolution) as u32 * scale,
        (g.x_max() / g.resolution) as u32 * scale,
    );
    let (mut wrong, mut count) = (0, 0);
    for r in 0..g.rows {
        for c in 0..g.cols {
            let x = (g.rows - 1 - r) as u32 * scale + scale / 2;
            let y = (g.cols - 1 - c) as u32 * scale + scale / 2;
            if cross && x.abs_diff(origin.0) <= 7 && y.abs_diff(origin.1) <= 7 {
                continue;
            }
            let differs =
                img.get_pixel(ipm.0 + x, ipm.1 + y) != img.get_pixel(tinted.0 + x, tinted.1 + y);
            wrong += usize::from(differs != (drivable[r * g.cols + c] == 1));
            count += usize::from(differs);
        }
    }
    (wrong, count)
}

#[test]
fn the_docs_scripts_tint_the_raster_where_it_lies_and_split_its_outline() {
    let tmp = tempfile::tempdir().unwrap();
    let (out, bag) = (tmp.path().join("ds"), tmp.path().join("bag"));
    convert(&fixture(), &out, Some(&bag)).unwrap();
    let (map, renders) = (tmp.path().join("map"), tmp.path().join("renders"));
    let rep = Command::new(env!("CARGO_BIN_EXE_genmapping"))
        .arg("replay")
        .arg(&bag)
        .arg("--out")
        .arg(&map)
        .arg("--png")
        .arg(&renders)
        .output()
        .unwrap();
    assert!(
        rep.status.success(),
        "{}",
        String::from_utf8_lossy(&rep.stderr)
    );

    // The overlay of frame 1 (key frame 18, at the roundabout): the tinted copy differs from
    // the IPM image on exactly the cells the raster calls drivable, so the picture shows the
    // raster where the score puts it.
    let sheet = tmp.path().join("overlay.png");
    common::python::run_test_script(
        "docs/real_drivable_overlay.py",
        &[&sheet, &out, &renders, Path::new("1")],
    );
    let sheet = image::open(&sheet).unwrap().into_rgb8();
    let ds = Dataset::open(&out).unwrap();
    let g = ds.grid().unwrap();
    let drivable = ds.load(1).unwrap().frame.drivable;
    assert_eq!(drivable.len(), g.len());
    // Replay panels draw a cell as 2×2 pixels, rows across and columns up; the overlay puts a
    // 14-pixel label above the pair and 10 pixels between its two panels.
    let (scale, label, gap) = (2u32, 14u32, 10u32);
    let width = g.rows as u32 * scale;
    assert_eq!(
        (sheet.width(), sheet.height()),
        (2 * width + gap, label + g.cols as u32 * scale)
    );
    // The script tints the cross too, so every cell counts.
    let (wrong, _) = tint_against_raster(
        &sheet,
        &g,
        &drivable,
        (0, label),
        (width + gap, label),
        false,
    );
    let road = drivable.iter().filter(|&&d| d == 1).count();
    assert!(road > g.len() / 4, "{road} drivable cells");
    assert_eq!(wrong, 0, "cells tinted against the raster");

    // The split of the true boundary: shares of the whole, recalls within [0, 1], and the
    // roundabout island of key frame 18 among the regions the drivable area encloses.
    let text = common::python::run_test_script("docs/real_truth_kinds.py", &[&map, &bag, &out]);
    let text = String::from_utf8_lossy(&text);
    assert!(text.starts_with("4 frames, "), "{text}");
    let numbers = |kind: &str| -> Vec<f64> {
        let line = text
            .lines()
            .find(|l| l.trim_start().starts_with(kind))
            .unwrap_or_else(|| panic!("no {kind} line in\n{text}"));
        line.split([' ', ','])
            .filter_map(|w| w.parse().ok())
            .collect()
    };
    let (enclosed, open) = (numbers("enclosed:"), numbers("open:"));
    // share, recall of the node, the frame count of the control's offset, its recall
    assert_eq!((enclosed.len(), open.len()), (4, 4), "{text}");
    assert!((enclosed[0] + open[0] - 1.0).abs() < 0.011, "{text}");
    assert!(enclosed[0] > 0.05, "no island among the regions: {text}");
    for v in [enclosed[1], enclosed[3], open[1], open[3]] {
        assert!((0.0..=1.0).contains(&v), "{text}");
    }
    assert_eq!(
        enclosed[2], 2.0,
        "the control is the frame half the drive away: {text}"
    );
}

#[test]
fn render_tints_the_raster_over_the_ipm_image_in_a_fifth_panel() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("ds");
    convert(&fixture(), &out, None).unwrap();
    let png = tmp.path().join("mosaic.png");
    let o = Command::new(env!("CARGO_BIN_EXE_genmapping"))
        .arg("render")
        .arg(&out)
        .args(["--frame", "1", "--out"])
        .arg(&png)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img = image::open(&png).unwrap().into_rgb8();
    let ds = Dataset::open(&out).unwrap();
    let g = ds.grid().unwrap();
    let drivable = ds.load(1).unwrap().frame.drivable;
    // Default tiles are 400×300 in two rows; below them, 10 pixels down, five panels of 2×2
    // pixels a cell, 10 apart: IPM, prior, truth, truth over IPM, drivable area over IPM.
    let (scale, top, gap) = (2u32, 610u32, 10u32);
    let panel_w = g.rows as u32 * scale;
    assert_eq!(
        (img.width(), img.height()),
        (5 * panel_w + 4 * gap, top + g.cols as u32 * scale)
    );
    let fifth = 4 * (panel_w + gap);
    let (wrong, tinted) = tint_against_raster(&img, &g, &drivable, (0, top), (fifth, top), true);
    assert_eq!(wrong, 0, "cells tinted against the raster");
    assert!(tinted > g.len() / 4, "{tinted} cells tinted");
}
