use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::*;
use crate::geometry::{CameraModel, Distortion};

fn rig(name: &str) -> Rig {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../params/rigs/{name}.yaml"));
    Rig::load(&path).unwrap()
}

/// Optical frame (x right, y down, z forward) → base_link (x forward, y left, z up), level.
fn forward_rotation() -> UnitQuaternion<f64> {
    let m = Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

fn forward_camera(distortion: Distortion) -> RigCamera {
    let k = [1000.0, 0.0, 800.0, 0.0, 1000.0, 450.0, 0.0, 0.0, 1.0];
    RigCamera {
        model: CameraModel::new("front", "front_optical", 1600, 900, &k, distortion).unwrap(),
        base_link_from_camera: Isometry3::from_parts(
            Translation3::new(1.0, 0.0, 1.5),
            forward_rotation(),
        ),
    }
}

/// IPM of feature maps whose channels are the pixel coordinates u and v of `cam` alone:
/// bilinear sampling of a linear function is exact, so the result holds the projected pixel of
/// every cell centre (channel 0: u, channel 1: v).
fn uv_ipm(cam: &RigCamera, grid: &BevGrid) -> MapIpm {
    let (w, h) = (cam.model.width as usize, cam.model.height as usize);
    let mut data = vec![0.0f32; 2 * w * h];
    for v in 0..h {
        for u in 0..w {
            data[v * w + u] = u as f32;
            data[w * h + v * w + u] = v as f32;
        }
    }
    let rig = Rig {
        name: "one".into(),
        source: String::new(),
        cameras: vec![cam.clone()],
    };
    let view = MapView {
        channels: 2,
        height: h,
        width: w,
        data: &data,
    };
    IpmLut::build(&rig, grid, 0.0)
        .apply_maps(&[Some(view)])
        .unwrap()
}

#[test]
fn cells_sample_the_pixel_computed_by_hand() {
    let cam = forward_camera(Distortion::None);
    let grid = BevGrid::default();
    let out = uv_ipm(&cam, &grid);
    let n = grid.len();
    // Cell (row 106, col 269): centre (x, y) = (10.425, 0.975). Relative to the camera at
    // (1, 0, 1.5): d = (9.425, 0.975, −1.5) → optical (−0.975, 1.5, 9.425);
    // u = 1000·(−0.975/9.425) + 800 = 696.552, v = 1000·(1.5/9.425) + 450 = 609.151.
    let (r, c) = (106, 269);
    let (x, y) = grid.cell_center(r, c);
    assert!((x - 10.425).abs() < 1e-9 && (y - 0.975).abs() < 1e-9);
    let cell = r * grid.cols + c;
    assert_eq!(out.count[cell], 1);
    assert!(
        (out.data[cell] - 696.552).abs() < 1e-2,
        "u {}",
        out.data[cell]
    );
    assert!(
        (out.data[n + cell] - 609.151).abs() < 1e-2,
        "v {}",
        out.data[n + cell]
    );
    // Nothing behind the camera, nothing beside or above the horizon is sampled.
    for row in 0..grid.rows {
        for col in 0..grid.cols {
            let (x, _) = grid.cell_center(row, col);
            if out.count[row * grid.cols + col] > 0 {
                assert!(
                    x > 1.0 + 1.5 * 450.0 / 1000.0 - 1e-6,
                    "cell at x = {x} seen"
                );
            }
        }
    }
    // Every sampled pixel is on the image.
    for cell in 0..n {
        if out.count[cell] > 0 {
            assert!((-0.5..1599.5).contains(&out.data[cell]));
            assert!((-0.5..899.5).contains(&out.data[n + cell]));
        }
    }
}

#[test]
fn distorted_camera_samples_the_distorted_pixel() {
    let d =
        Distortion::from_ros("front", "plumb_bob", &[-0.28, -0.04, 0.001, 0.0005, 0.1]).unwrap();
    let cam = forward_camera(d);
    let grid = BevGrid::default();
    let out = uv_ipm(&cam, &grid);
    let n = grid.len();
    // Cell (row 120, col 243): centre (6.525, 3.075): optical (−3.075, 1.5, 5.525) / 5.525.
    let (x, y) = (-3.075 / 5.525_f64, 1.5 / 5.525_f64);
    let r2 = x * x + y * y;
    let radial = 1.0 + r2 * (-0.28 + r2 * (-0.04 + r2 * 0.1));
    let xd = x * radial + 2.0 * 0.001 * x * y + 0.0005 * (r2 + 2.0 * x * x);
    let yd = y * radial + 0.001 * (r2 + 2.0 * y * y) + 2.0 * 0.0005 * x * y;
    let cell = 120 * grid.cols + 243;
    let (cx, cy) = grid.cell_center(120, 243);
    assert!((cx - 6.525).abs() < 1e-9 && (cy - 3.075).abs() < 1e-9);
    assert!((out.data[cell] as f64 - (1000.0 * xd + 800.0)).abs() < 1e-2);
    assert!((out.data[n + cell] as f64 - (1000.0 * yd + 450.0)).abs() < 1e-2);
}

fn checker(x: f64, y: f64) -> [u8; 3] {
    if (x.floor() as i64 + y.floor() as i64).rem_euclid(2) == 0 {
        [230, 230, 230]
    } else {
        [20, 20, 20]
    }
}

/// Renders a checkerboard through `rig` at `scale` of its native size and checks that IPM
/// puts every square back where it is on the ground, out to `range` metres.
fn checkerboard_comes_out_straight(rig: &Rig, scale: f64, range: f64) {
    let sizes: Vec<_> = rig
        .cameras
        .iter()
        .map(|c| {
            (
                (c.model.width as f64 * scale).round() as u32,
                (c.model.height as f64 * scale).round() as u32,
            )
        })
        .collect();
    let rig = rig.resized(&sizes).unwrap();
    let images: Vec<Vec<u8>> = rig
        .cameras
        .iter()
        .map(|c| render_plane(c, 0.0, [0, 0, 255], checker))
        .collect();
    let views: Vec<_> = rig
        .cameras
        .iter()
        .zip(&images)
        .map(|(c, d)| {
            Some(RgbView {
                width: c.model.width as usize,
                height: c.model.height as usize,
                data: d,
            })
        })
        .collect();
    let grid = BevGrid::default();
    let ipm = IpmLut::build(&rig, &grid, 0.0).apply_rgb(&views).unwrap();
    let (mut checked, mut right) = (0usize, 0usize);
    for row in 0..grid.rows {
        for col in 0..grid.cols {
            let (x, y) = grid.cell_center(row, col);
            let edge = |v: f64| (v - v.round()).abs();
            let cell = row * grid.cols + col;
            if ipm.mask[cell] == 0 || x.hypot(y) > range || edge(x) < 0.12 || edge(y) < 0.12 {
                continue;
            }
            checked += 1;
            let want = checker(x, y);
            let got = &ipm.rgb[cell * 3..cell * 3 + 3];
            if (0..3).all(|c| (got[c] as i32 - want[c] as i32).abs() < 60) {
                right += 1;
            }
        }
    }
    assert!(checked > 5_000, "only {checked} cells checked");
    let frac = right as f64 / checked as f64;
    assert!(frac > 0.99, "{}: {right}/{checked} cells right", rig.name);
}

#[test]
fn checkerboard_comes_out_straight_through_nuscenes() {
    checkerboard_comes_out_straight(&rig("nuscenes"), 0.5, 12.0);
}

#[test]
fn checkerboard_comes_out_straight_through_argoverse2_distortion() {
    checkerboard_comes_out_straight(&rig("argoverse2"), 0.5, 12.0);
}

#[test]
fn feature_ipm_at_one_eighth_agrees_with_downsampled_image_ipm() {
    // 800×448 renders so that 1/8 is an exact 100×56 feature map.
    let base = rig("nuscenes");
    let rig_img = base.resized(&vec![(800, 448); base.cameras.len()]).unwrap();
    let rig_feat = base.resized(&vec![(100, 56); base.cameras.len()]).unwrap();
    let smooth = |x: f64, y: f64| {
        let v = 128.0 + 60.0 * (x / 3.0).sin() + 50.0 * (y / 2.5).cos();
        [v as u8; 3]
    };
    let images: Vec<Vec<u8>> = rig_img
        .cameras
        .iter()
        .map(|c| render_plane(c, 0.0, [128, 128, 128], smooth))
        .collect();
    // Box-filter 8×8 blocks: the feature pixel (u′, v′) covers image pixels 8u′ … 8u′ + 7,
    // whose centre is (u′ + 0.5)·8 − 0.5, the scaling convention of docs/DESIGN.md, Frames.
    let feats: Vec<Vec<f32>> = images
        .iter()
        .map(|img| {
            let mut f = vec![0.0f32; 100 * 56];
            for v in 0..448 {
                for u in 0..800 {
                    f[(v / 8) * 100 + u / 8] += img[(v * 800 + u) * 3] as f32 / 64.0;
                }
            }
            f
        })
        .collect();
    let grid = BevGrid::default();
    let coarse = grid.downsampled(8);
    let img_views: Vec<_> = images
        .iter()
        .map(|d| {
            Some(RgbView {
                width: 800,
                height: 448,
                data: d,
            })
        })
        .collect();
    let full = IpmLut::build(&rig_img, &grid, 0.0)
        .apply_rgb(&img_views)
        .unwrap();
    let feat_views: Vec<_> = feats
        .iter()
        .map(|d| {
            Some(MapView {
                channels: 1,
                height: 56,
                width: 100,
                data: d,
            })
        })
        .collect();
    let fipm = IpmLut::build(&rig_feat, &coarse, 0.0)
        .apply_maps(&feat_views)
        .unwrap();
    let (mut n, mut err) = (0usize, 0.0f64);
    for r in 0..coarse.rows {
        for c in 0..coarse.cols {
            let (x, y) = coarse.cell_center(r, c);
            if fipm.count[r * coarse.cols + c] == 0 || x.hypot(y) > 20.0 {
                continue;
            }
            // Mean of the 8×8 fine cells under the coarse cell, where all of them are seen.
            let mut sum = 0.0;
            let mut all = true;
            for rr in r * 8..(r * 8 + 8).min(grid.rows) {
                for cc in c * 8..(c * 8 + 8).min(grid.cols) {
                    let cell = rr * grid.cols + cc;
                    all &= full.mask[cell] > 0;
                    sum += full.rgb[cell * 3] as f64;
                }
            }
            if !all {
                continue;
            }
            let fine = sum / 64.0;
            err += (fine - fipm.data[r * coarse.cols + c] as f64).abs();
            n += 1;
        }
    }
    assert!(n > 300, "only {n} coarse cells compared");
    let mae = err / n as f64;
    // The texture spans ±110 grey levels; both IPMs agree to a few.
    assert!(mae < 6.0, "mean abs difference {mae:.2} over {n} cells");
}

#[test]
fn real_rig_coverage_and_ego_hole() {
    let grid = BevGrid::default();
    let nu = IpmLut::build(&rig("nuscenes"), &grid, 0.0);
    let av = IpmLut::build(&rig("argoverse2"), &grid, 0.0);
    let (cn, ca) = (nu.coverage(), av.coverage());
    eprintln!("coverage: nuscenes {cn:.4}, argoverse2 {ca:.4}");
    assert!((0.93..0.975).contains(&cn), "nuscenes coverage {cn}");
    assert!((0.90..0.99).contains(&ca), "argoverse2 coverage {ca}");
    // Under the car (x ∈ [0.5, 2.5], |y| < 0.8) no camera sees the road.
    for lut in [&nu, &av] {
        let count = lut.coverage_count();
        let mut hole = 0;
        for r in 0..grid.rows {
            for c in 0..grid.cols {
                let (x, y) = grid.cell_center(r, c);
                if (0.5..2.5).contains(&x) && y.abs() < 0.8 {
                    assert_eq!(count[r * grid.cols + c], 0, "cell ({x}, {y}) seen");
                    hole += 1;
                }
            }
        }
        assert!(hole > 100);
        // Far ahead on the centre line is seen by the front camera.
        let (r, c) = grid.cell_of(20.0, 0.0).unwrap();
        assert!(count[r * grid.cols + c] >= 1);
    }
}

#[test]
fn cache_rebuilds_only_the_camera_that_changed() {
    let grid = BevGrid::default();
    let mut rig = rig("nuscenes");
    let mut cache = IpmCache::new();
    let before = cache.get(&rig, &grid, 0.0).clone();
    assert_eq!(cache.rebuilds(), 6);
    cache.get(&rig, &grid, 0.0);
    assert_eq!(cache.rebuilds(), 6, "an unchanged rig rebuilt a table");
    // Yaw the back camera by 10°: only its table is rebuilt, its footprint moves.
    let back = 4;
    let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 10f64.to_radians());
    let pose = &mut rig.cameras[back].base_link_from_camera;
    pose.rotation = yaw * pose.rotation;
    let after = cache.get(&rig, &grid, 0.0).clone();
    assert_eq!(cache.rebuilds(), 7);
    for i in 0..6 {
        let same = before.cameras[i].taps == after.cameras[i].taps;
        assert_eq!(same, i != back, "camera {i}");
    }
    // A new grid rebuilds everything.
    cache.get(&rig, &grid.downsampled(4), 0.0);
    assert_eq!(cache.rebuilds(), 13);
}

#[test]
fn missing_camera_falls_back_to_the_others() {
    let base = rig("nuscenes");
    let rig = base.resized(&[(160, 90); 6]).unwrap();
    let grid = BevGrid::default();
    let lut = IpmLut::build(&rig, &grid, 0.0);
    let imgs: Vec<Vec<u8>> = (0..6).map(|i| vec![40 * i as u8; 160 * 90 * 3]).collect();
    let mut views: Vec<_> = imgs
        .iter()
        .map(|d| {
            Some(RgbView {
                width: 160,
                height: 90,
                data: d,
            })
        })
        .collect();
    let all = lut.apply_rgb(&views).unwrap();
    views[1] = None; // CAM_FRONT missing
    let some = lut.apply_rgb(&views).unwrap();
    let (r, c) = grid.cell_of(20.0, 0.0).unwrap();
    let ahead = r * grid.cols + c;
    assert_eq!(all.count[ahead], 1);
    assert_eq!(all.rgb[ahead * 3], 40, "front camera's value");
    assert_eq!(some.mask[ahead], 0, "only the front camera sees 20 m ahead");
    let (r, c) = grid.cell_of(-10.0, 0.0).unwrap();
    let behind = r * grid.cols + c;
    assert_eq!(
        some.rgb[behind * 3],
        all.rgb[behind * 3],
        "the back is unaffected"
    );
    assert!(
        some.mask.iter().filter(|&&m| m > 0).count() < all.mask.iter().filter(|&&m| m > 0).count()
    );
    // Mean of overlapping cameras: a cell seen by two has the mean of their values.
    let two = all.count.iter().position(|&k| k == 2).unwrap();
    let v = all.rgb[two * 3];
    assert!(
        v.is_multiple_of(20) && v > 0,
        "mean of two camera values, got {v}"
    );
}

#[test]
fn inputs_that_do_not_fit_are_errors() {
    let base = rig("nuscenes");
    let rig = base.resized(&[(16, 9); 6]).unwrap();
    let lut = IpmLut::build(&rig, &BevGrid::default().downsampled(10), 0.0);
    let data = vec![0u8; 16 * 9 * 3];
    let ok = RgbView {
        width: 16,
        height: 9,
        data: &data,
    };
    assert_eq!(
        lut.apply_rgb(&[Some(ok)]).unwrap_err(),
        IpmError::CameraCount {
            expected: 6,
            got: 1
        }
    );
    let mut views = vec![Some(ok); 6];
    views[2] = Some(RgbView {
        width: 32,
        height: 18,
        data: &data,
    });
    let e = lut.apply_rgb(&views).unwrap_err();
    assert!(e.to_string().contains("CAM_FRONT_RIGHT"), "{e}");
    views[2] = Some(RgbView {
        width: 16,
        height: 9,
        data: &data[1..],
    });
    assert!(matches!(
        lut.apply_rgb(&views),
        Err(IpmError::Buffer { .. })
    ));
    let f1 = vec![0.0f32; 2 * 16 * 9];
    let f2 = vec![0.0f32; 3 * 16 * 9];
    let mut maps: Vec<_> = (0..6)
        .map(|_| {
            Some(MapView {
                channels: 2,
                height: 9,
                width: 16,
                data: &f1,
            })
        })
        .collect();
    maps[3] = Some(MapView {
        channels: 3,
        height: 9,
        width: 16,
        data: &f2,
    });
    assert!(matches!(
        lut.apply_maps(&maps),
        Err(IpmError::Channels { .. })
    ));
}

#[test]
fn plane_height_moves_the_footprint() {
    // A plane 0.5 m higher is closer to the camera: the same pixel row maps nearer.
    let cam = forward_camera(Distortion::None);
    let rig = Rig {
        name: "one".into(),
        source: String::new(),
        cameras: vec![cam],
    };
    let grid = BevGrid::default();
    let low = IpmLut::build(&rig, &grid, 0.0);
    let high = IpmLut::build(&rig, &grid, 0.5);
    // Nearest seen x: camera at 1.5 m with half vertical FoV atan(450/1000).
    let nearest = |lut: &IpmLut| {
        let count = lut.coverage_count();
        (0..grid.len())
            .filter(|&i| count[i] > 0)
            .map(|i| grid.cell_center(i / grid.cols, i % grid.cols).0)
            .fold(f64::INFINITY, f64::min)
    };
    let (a, b) = (nearest(&low), nearest(&high));
    assert!((a - (1.0 + 1.5 / 0.45)).abs() < 0.16, "{a}");
    assert!((b - (1.0 + 1.0 / 0.45)).abs() < 0.16, "{b}");
}

#[test]
fn sparse_table_equals_feature_ipm_with_a_camera_absent() {
    // The gather table is what the network runs; it must give exactly what apply_maps gives,
    // also when a camera is missing and the others take over its cells.
    let rig = rig("nuscenes").resized(&[(22, 8); 6]).unwrap();
    let grid = BevGrid::default().downsampled(8);
    let lut = IpmLut::build(&rig, &grid, 0.0);
    let maps: Vec<Vec<f32>> = (0..rig.cameras.len())
        .map(|k| {
            (0..8 * 22)
                .map(|i| (i * 7 + k * 131) as f32 % 17.0)
                .collect()
        })
        .collect();
    let present = [true, false, true, true, true, true];
    let views: Vec<_> = maps
        .iter()
        .zip(present)
        .map(|(m, p)| {
            p.then_some(MapView {
                channels: 1,
                height: 8,
                width: 22,
                data: m,
            })
        })
        .collect();
    let reference = lut.apply_maps(&views).unwrap();
    let sparse = lut.sparse(&present);
    assert_eq!(sparse.count, reference.count);
    assert_eq!(sparse.source_len, 6 * 8 * 22);
    let source: Vec<f32> = maps.concat();
    let out = sparse.apply(&source);
    for (cell, (a, b)) in out.iter().zip(&reference.data).enumerate() {
        assert!((a - b).abs() < 1e-4, "cell {cell}: {a} vs {b}");
    }
    // Mirrored table = mirrored output.
    let flipped = sparse.flip_rows(grid.rows).apply(&source);
    for r in 0..grid.rows {
        for c in 0..grid.cols {
            let a = flipped[r * grid.cols + c];
            let b = out[(grid.rows - 1 - r) * grid.cols + c];
            assert_eq!(a, b, "row {r} col {c}");
        }
    }
}
