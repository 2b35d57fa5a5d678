//! `genmapping openlane` on real OpenLane frames (the two frames of OpenLane's evaluation
//! example, copied into `tests/data/openlane` with their attribution): the dataset it writes,
//! the camera pose it derives, the ground truth's alignment with the lane paint in the real
//! image, the binary with a bag, and bad input.
//!
//! With `OPENLANE_CHECK_PNG=FILE` set, the alignment test also writes the IPM image of frame 0
//! with the ground truth over it (divider red, boundary blue, unlabelled cells darkened).

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common;

use genmapping::classes::ElementClass;
use genmapping::grid::BevGrid;
use genmapping::ipm::{IpmImage, IpmLut};
use genmapping::real::openlane;
use genmapping::real::{GT_UNLABELLED, RealError};
use genmapping::sim::Dataset;
use genmapping::sim::dataset::LoadedFrame;
use nalgebra::Vector3;

const SEGMENT: &str = "segment-10203656353524179475_7625_000_7645_000_with_camera_labels";
const STEMS: [&str; 2] = ["152268801497018700", "152268801507012900"];

fn fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/openlane")
}

fn images() -> PathBuf {
    fixture().join("images")
}

fn lane3d() -> PathBuf {
    fixture().join("lane3d")
}

fn converted(dir: &Path) -> Dataset {
    let out = dir.join("ds");
    // The folders that hold the segment folder: the converter finds the segment in both.
    let got = openlane::convert(&images(), &lane3d(), &out, None).expect("converts");
    assert_eq!(got, out);
    Dataset::open(&out).expect("reads back")
}

fn count(gt: &[u8], v: u8) -> usize {
    gt.iter().filter(|&&c| c == v).count()
}

/// The dataset's size, labelled classes, provenance and camera list.
fn check_manifest(ds: &Dataset) {
    assert_eq!(ds.len(), 2);
    assert_eq!(
        ds.labelled(),
        [true, false, true],
        "divider and boundary only"
    );
    let m = ds.manifest();
    assert_eq!(m.version, 2);
    let prov = m.provenance.as_ref().expect("provenance");
    assert_eq!(prov.scene, SEGMENT);
    assert!(prov.dataset.contains("OpenLane"), "{}", prov.dataset);
    assert!(
        prov.licence.contains("Apache-2.0") && prov.licence.contains("Waymo"),
        "{}",
        prov.licence
    );
    let names: Vec<&str> = m.cameras.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["FRONT"]);
}

/// Frame `k`'s stamps come from its file stem, it has no pose, and its JPEG is the source's.
fn check_stamps_and_image(ds: &Dataset, base: &Path, f: &LoadedFrame, k: usize, stem: &str) {
    // Stems are Waymo microseconds × 100.
    let stamp = stem.parse::<i64>().unwrap() * 10;
    assert_eq!(f.meta.stamp_ns, Some(stamp));
    assert_eq!(f.meta.camera_stamps_ns, Some(vec![stamp]));
    assert_eq!(
        (f.frame.pose.x, f.frame.pose.y, f.frame.pose.yaw),
        (0.0, 0.0, 0.0),
        "no pose in these files"
    );
    let img = &f.frame.images[0];
    assert_eq!((img.width, img.height), (1920, 1280));
    // The JPEG is the source's bytes.
    let ours = fs::read(ds_dir(ds, base, k).join("images/FRONT.jpg")).unwrap();
    let theirs = fs::read(images().join(SEGMENT).join(format!("{stem}.jpg"))).unwrap();
    assert!(ours == theirs, "frame {k}: the JPEG was re-encoded");
}

/// Frame `k`'s front camera: its intrinsics, where it sits on the car and where it looks.
fn check_front_camera(f: &LoadedFrame, k: usize) {
    let cam = &f.rig.cameras[0];
    assert_eq!(cam.model.frame_id, "front_optical_frame");
    assert!((cam.model.fx - 2059.047).abs() < 0.01, "{}", cam.model.fx);
    let pos = cam.position();
    assert!(
        (1.5..2.5).contains(&pos.z),
        "frame {k}: camera {:.2} m above base_link",
        pos.z
    );
    // Waymo: the front camera sits ~1.5 m ahead of the rear axle, on the centre line.
    assert!((1.0..2.0).contains(&pos.x) && pos.y.abs() < 0.2, "{pos:?}");
    let r = cam.base_link_from_camera.rotation;
    let forward = r * Vector3::z();
    let right = r * Vector3::x();
    let down = r * Vector3::y();
    assert!(
        forward.x > 0.99,
        "frame {k}: optical z is {forward:?} in base_link"
    );
    assert!(forward.z.abs() < 0.05, "small pitch: {forward:?}");
    assert!(right.y < -0.99, "optical x is the car's right: {right:?}");
    assert!(down.z < -0.99, "optical y is down: {down:?}");
}

/// Frame `k`'s ground truth: unlabelled behind the car and outside the view, and enough
/// divider, boundary and background cells in front, with no crossings.
fn check_ground_truth_cells(f: &LoadedFrame, grid: &BevGrid, k: usize) {
    let gt = &f.frame.gt;
    assert_eq!(gt.len(), grid.len());
    for row in 0..grid.rows {
        for col in 0..grid.cols {
            let (x, _) = grid.cell_center(row, col);
            if x < 3.0 {
                assert_eq!(
                    gt[row * grid.cols + col],
                    GT_UNLABELLED,
                    "({x}) behind or under the car"
                );
            }
        }
    }
    // Outside the camera's field of view (far left at 5 m ahead) nothing is labelled.
    assert_eq!(gt_at(gt, grid, 5.0, 14.0), GT_UNLABELLED);
    let divider = count(gt, 1);
    let boundary = count(gt, 3);
    let background = count(gt, 0);
    assert!(divider > 300, "frame {k}: {divider} divider cells");
    assert!(boundary > 100, "frame {k}: {boundary} boundary cells");
    assert!(
        background > 5000,
        "frame {k}: {background} background cells"
    );
    assert_eq!(count(gt, 2), 0, "no crossing labels");
    assert!(
        count(gt, GT_UNLABELLED) > grid.len() / 2,
        "the front camera sees less than half the grid"
    );
}

/// The ground-truth class of the cell holding `(x, y)`.
fn gt_at(gt: &[u8], grid: &BevGrid, x: f64, y: f64) -> u8 {
    let (r, c) = grid.cell_of(x, y).unwrap();
    gt[r * grid.cols + c]
}

/// Frame `k`'s elements: the ego lane's right-hand line where the annotation has it, drawn
/// into the grid, nothing behind 3 m and no crossings.
fn check_elements(f: &LoadedFrame, grid: &BevGrid, k: usize) {
    // The right-hand lane line of the ego lane, ~1.8 m right of the car at 20 m (the
    // annotation): a divider cell there, none 1 m further right.
    let ahead: Vec<_> = f
        .frame
        .elements
        .iter()
        .filter(|e| e.class == ElementClass::Divider)
        .flat_map(|e| e.points.iter())
        .filter(|p| (19.0..21.0).contains(&p[0]) && (-2.5..-1.0).contains(&p[1]))
        .collect();
    assert!(!ahead.is_empty(), "frame {k}: no divider near (20, −1.8)");
    let y = ahead[0][1];
    assert_eq!(gt_at(&f.frame.gt, grid, ahead[0][0], y), 1);
    assert!(
        f.frame
            .elements
            .iter()
            .all(|e| e.points.iter().all(|p| p[0] > 3.0))
    );
    assert!(
        f.frame
            .elements
            .iter()
            .all(|e| e.class != ElementClass::PedCrossing),
        "OpenLane has no crossings"
    );
}

#[test]
fn the_fixture_converts_into_two_front_camera_frames_with_partial_ground_truth() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = converted(tmp.path());
    check_manifest(&ds);
    let grid = ds.grid().unwrap();
    for (k, stem) in STEMS.iter().enumerate() {
        let f = ds.load(k).unwrap();
        check_stamps_and_image(&ds, tmp.path(), &f, k, stem);
        check_front_camera(&f, k);
        check_ground_truth_cells(&f, &grid, k);
        check_elements(&f, &grid, k);
    }
}

fn ds_dir(ds: &Dataset, base: &Path, k: usize) -> PathBuf {
    base.join("ds").join(&ds.manifest().frames[k].dir)
}

fn ipm_of(f: &LoadedFrame, grid: &BevGrid) -> IpmImage {
    let views = f.frame.views();
    IpmLut::build(&f.rig, grid, 0.0).apply_rgb(&views).unwrap()
}

fn grey(ipm: &IpmImage, j: usize) -> f64 {
    let p = &ipm.rgb[3 * j..3 * j + 3];
    (f64::from(p[0]) + f64::from(p[1]) + f64::from(p[2])) / 3.0
}

/// How bright the IPM image is on the divider cells of `gt` moved `dr` rows sideways: the mean
/// over the line's crossings of the grid columns of the brightest cell in the crossing, and
/// the share of its cells brighter than the road by 20 grey levels (paint). Only cells seen
/// at the moved place count.
///
/// A plain mean over the cells hardly moves: the lines are 5 cells thick on 1-cell paint and
/// the dashed ones are 3/4 gap.
fn paint_on_dividers(ipm: &IpmImage, gt: &[u8], grid: &BevGrid, dr: i64) -> (f64, f64) {
    let mut road: Vec<f64> = (0..grid.len())
        .filter(|&i| gt[i] == 0 && ipm.count[i] > 0)
        .map(|i| grey(ipm, i))
        .collect();
    assert!(
        road.len() > 1000,
        "only {} background cells seen",
        road.len()
    );
    road.sort_by(f64::total_cmp);
    let paint = road[road.len() / 2] + 20.0;
    let (mut peaks, mut crossings, mut bright, mut cells) = (0.0, 0usize, 0usize, 0usize);
    for col in 0..grid.cols {
        let mut peak: Option<f64> = None;
        for r in 0..=grid.rows as i64 {
            let here = r < grid.rows as i64 && gt[r as usize * grid.cols + col] == 1;
            let moved = r + dr;
            let j =
                (moved >= 0 && moved < grid.rows as i64).then(|| moved as usize * grid.cols + col);
            if let Some(j) = j.filter(|&j| here && ipm.count[j] > 0) {
                let g = grey(ipm, j);
                cells += 1;
                bright += usize::from(g > paint);
                peak = Some(peak.map_or(g, |p: f64| p.max(g)));
            } else if !here && let Some(p) = peak.take() {
                peaks += p;
                crossings += 1;
            }
        }
    }
    assert!(crossings > 100, "only {crossings} divider crossings seen");
    (peaks / crossings as f64, bright as f64 / cells as f64)
}

#[test]
fn the_divider_ground_truth_lies_on_the_lane_paint_of_the_real_image() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = converted(tmp.path());
    let grid = ds.grid().unwrap();
    // 1 m sideways, in rows: what a wrong axis, sign or ground height would look like.
    let s = (1.0 / grid.resolution).round() as i64;
    for k in 0..ds.len() {
        let f = ds.load(k).unwrap();
        let ipm = ipm_of(&f, &grid);
        let gt = &f.frame.gt;
        let on = paint_on_dividers(&ipm, gt, &grid, 0);
        let left = paint_on_dividers(&ipm, gt, &grid, s);
        let right = paint_on_dividers(&ipm, gt, &grid, -s);
        eprintln!(
            "frame {k}: divider crossings peak {:.1} / paint share {:.3}; 1 m left {:.1} / {:.3}; \
             1 m right {:.1} / {:.3}",
            on.0, on.1, left.0, left.1, right.0, right.1
        );
        if k == 0
            && let Some(png) = std::env::var_os("OPENLANE_CHECK_PNG")
        {
            write_check_png(Path::new(&png), &ipm, gt, &grid);
            write_zoom_png(&Path::new(&png).with_extension("zoom.png"), &ipm, &f, &grid);
            write_camera_png(&Path::new(&png).with_extension("camera.png"), &f);
        }
        assert!(
            on.0 > left.0.max(right.0) + 3.0,
            "frame {k}: divider crossings {:.1} not brighter than 1 m beside them ({:.1}, {:.1}): \
             the ground truth is misplaced",
            on.0,
            left.0,
            right.0
        );
        assert!(
            on.1 > 2.5 * left.1.max(right.1),
            "frame {k}: paint on {:.3} of the divider cells, {:.3} / {:.3} 1 m beside them",
            on.1,
            left.1,
            right.1
        );
    }
}

/// The IPM image with the ground truth over it, 2× (the car drives to the right).
fn write_check_png(path: &Path, ipm: &IpmImage, gt: &[u8], grid: &BevGrid) {
    let scale = 2u32;
    let mut img = image::RgbImage::new(grid.cols as u32 * scale, grid.rows as u32 * scale);
    for (x, y, px) in img.enumerate_pixels_mut() {
        let (r, c) = ((y / scale) as usize, (x / scale) as usize);
        let i = r * grid.cols + c;
        let p = [ipm.rgb[3 * i], ipm.rgb[3 * i + 1], ipm.rgb[3 * i + 2]];
        // Thin outlines keep the paint under the label visible.
        let edge = |v: u8| {
            let at = |rr: i64, cc: i64| {
                rr >= 0
                    && cc >= 0
                    && (rr as usize) < grid.rows
                    && (cc as usize) < grid.cols
                    && gt[rr as usize * grid.cols + cc as usize] == v
            };
            gt[i] == v
                && !(at(r as i64 - 1, c as i64)
                    && at(r as i64 + 1, c as i64)
                    && at(r as i64, c as i64 - 1)
                    && at(r as i64, c as i64 + 1))
        };
        *px = image::Rgb(if edge(1) {
            [255, 40, 40]
        } else if edge(3) {
            [40, 120, 255]
        } else if gt[i] == GT_UNLABELLED {
            p.map(|v| v / 3)
        } else {
            p
        });
    }
    img.save(path).unwrap();
    eprintln!("wrote {}", path.display());
}

#[test]
fn the_binary_converts_a_segment_folder_with_a_bag() {
    let tmp = tempfile::tempdir().unwrap();
    let (out, bag) = (tmp.path().join("ds"), tmp.path().join("bag"));
    let run = Command::new(env!("CARGO_BIN_EXE_genmapping"))
        .arg("openlane")
        .arg("--images")
        .arg(images().join(SEGMENT))
        .arg("--lane3d")
        .arg(lane3d().join(SEGMENT))
        .arg("--out")
        .arg(&out)
        .arg("--bag")
        .arg(&bag)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(
        stdout.contains("2 frames") && stdout.contains(SEGMENT),
        "{stdout}"
    );
    assert!(stdout.contains("cameras: [front]"), "{stdout}");
    let ds = Dataset::open(&out).unwrap();
    assert_eq!(ds.len(), 2);
    assert!(bag.join("metadata.yaml").is_file(), "no bag written");
}

/// A writable copy of the fixture (segment folders only) with `breakage` applied, converted
/// with a bag: returns the error, after checking that nothing was left behind.
fn broken(breakage: impl FnOnce(&Path, &Path)) -> String {
    let tmp = tempfile::tempdir().unwrap();
    let (img, lanes) = (tmp.path().join("images"), tmp.path().join("lane3d"));
    for (src, dst) in [
        (images().join(SEGMENT), &img),
        (lane3d().join(SEGMENT), &lanes),
    ] {
        fs::create_dir_all(dst).unwrap();
        for e in fs::read_dir(src).unwrap() {
            let e = e.unwrap();
            fs::copy(e.path(), dst.join(e.file_name())).unwrap();
        }
    }
    breakage(&img, &lanes);
    let (out, bag) = (tmp.path().join("ds"), tmp.path().join("bag"));
    let err: RealError =
        openlane::convert(&img, &lanes, &out, Some(&bag)).expect_err("the conversion fails");
    common::assert_nothing_left(&[&out, &bag], &err.to_string());
    err.to_string()
}

#[test]
fn bad_input_gives_a_named_error_and_writes_nothing() {
    let json = |l: &Path, k: usize| l.join(format!("{}.json", STEMS[k]));
    let jpg = |i: &Path, k: usize| i.join(format!("{}.jpg", STEMS[k]));

    let t = broken(|_, l| fs::write(json(l, 1), "{\"intrinsic\": [[1, 0").unwrap());
    assert!(
        t.contains(&format!("{}.json", STEMS[1])) && t.contains("not an OpenLane"),
        "{t}"
    );

    let t = broken(|i, _| fs::write(jpg(i, 0), b"<html>not a picture</html>").unwrap());
    assert!(
        t.contains(&format!("{}.jpg", STEMS[0])) && t.contains("not a JPEG"),
        "{t}"
    );

    let t = broken(|i, _| fs::remove_file(jpg(i, 1)).unwrap());
    assert!(
        t.contains("no image") && t.contains(&format!("{}.jpg", STEMS[1])),
        "{t}"
    );

    let t = broken(|_, l| {
        let text = fs::read_to_string(json(l, 0)).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let mut v = v;
        v["extrinsic"].as_array_mut().unwrap().pop();
        fs::write(json(l, 0), v.to_string()).unwrap();
    });
    assert!(t.contains("extrinsic") && t.contains("4×4"), "{t}");

    let t = broken(|_, l| {
        let text = fs::read_to_string(json(l, 0)).unwrap();
        let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
        v["lane_lines"][0]["xyz"].as_array_mut().unwrap().pop();
        fs::write(json(l, 0), v.to_string()).unwrap();
    });
    assert!(
        t.contains("lane_lines[0].xyz") && t.contains("expected 3"),
        "{t}"
    );

    let t = broken(|_, l| fs::rename(json(l, 0), l.join("frame.json")).unwrap());
    assert!(t.contains("frame.json") && t.contains("stamp"), "{t}");

    // An output that exists is refused, and left as it was.
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("ds");
    fs::create_dir(&out).unwrap();
    let e = openlane::convert(&images(), &lane3d(), &out, None).unwrap_err();
    assert!(e.to_string().contains("already exists"), "{e}");
    assert!(out.is_dir());
}

/// The IPM image of x ∈ [8, 30] m, y ∈ [−12, 6] m at 4 px per cell with the ground-truth
/// polylines drawn one pixel wide over it (the paint beside them stays visible).
fn write_zoom_png(path: &Path, ipm: &IpmImage, f: &LoadedFrame, grid: &BevGrid) {
    let s = 4.0;
    let (x0, x1, y0, y1) = (10.0, 26.0, -10.0, 4.0);
    let (w, h) = (
        ((x1 - x0) / grid.resolution * s) as u32,
        ((y1 - y0) / grid.resolution * s) as u32,
    );
    let mut img = image::RgbImage::new(w, h);
    for (px, py, out) in img.enumerate_pixels_mut() {
        let x = x0 + (f64::from(px) + 0.5) / s * grid.resolution;
        let y = y0 + (f64::from(py) + 0.5) / s * grid.resolution;
        if let Some((r, c)) = grid.cell_of(x, y) {
            let i = r * grid.cols + c;
            *out = image::Rgb([ipm.rgb[3 * i], ipm.rgb[3 * i + 1], ipm.rgb[3 * i + 2]]);
        }
    }
    for e in &f.frame.elements {
        let colour = if e.class == ElementClass::Boundary {
            [40, 120, 255]
        } else {
            [255, 40, 40]
        };
        for seg in e.points.windows(2) {
            for t in (0..50).step_by(5) {
                let a = f64::from(t) / 50.0;
                let x = seg[0][0] + a * (seg[1][0] - seg[0][0]);
                let y = seg[0][1] + a * (seg[1][1] - seg[0][1]);
                let px = ((x - x0) / grid.resolution * s) as i64;
                let py = ((y - y0) / grid.resolution * s) as i64;
                if px >= 0 && py >= 0 && (px as u32) < w && (py as u32) < h {
                    img.put_pixel(px as u32, py as u32, image::Rgb(colour));
                }
            }
        }
    }
    img.save(path).unwrap();
    eprintln!("wrote {}", path.display());
}

/// The camera image at half size with the ground-truth polylines (z = 0 in base_link)
/// projected into it.
fn write_camera_png(path: &Path, f: &LoadedFrame) {
    let im = &f.frame.images[0];
    let cam = &f.rig.cameras[0];
    let (w, h) = (im.width as u32 / 2, im.height as u32 / 2);
    let mut img = image::RgbImage::new(w, h);
    for (x, y, out) in img.enumerate_pixels_mut() {
        let i = ((2 * y) as usize * im.width + (2 * x) as usize) * 3;
        *out = image::Rgb([im.rgb[i], im.rgb[i + 1], im.rgb[i + 2]]);
    }
    let from_base = cam.base_link_from_camera.inverse();
    for e in &f.frame.elements {
        let colour = if e.class == ElementClass::Boundary {
            [40, 120, 255]
        } else {
            [255, 40, 40]
        };
        for seg in e.points.windows(2) {
            for t in 0..50 {
                let a = f64::from(t) / 50.0;
                let p = nalgebra::Point3::new(
                    seg[0][0] + a * (seg[1][0] - seg[0][0]),
                    seg[0][1] + a * (seg[1][1] - seg[0][1]),
                    0.0,
                );
                if let Some((u, v)) = cam.model.project(&(from_base * p).coords) {
                    let (px, py) = ((u / 2.0) as i64, (v / 2.0) as i64);
                    if px >= 0 && py >= 0 && (px as u32) < w && (py as u32) < h {
                        img.put_pixel(px as u32, py as u32, image::Rgb(colour));
                    }
                }
            }
        }
    }
    img.save(path).unwrap();
    eprintln!("wrote {}", path.display());
}
