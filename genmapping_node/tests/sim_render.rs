//! Simulated images agree with their ground truth; both rigs see the same world; determinism.

use std::path::PathBuf;

use genmapping::geometry::Rig;
use genmapping::grid::BevGrid;
use genmapping::ipm::{IpmLut, RgbView};
use genmapping::sim::{SimFrame, Simulator, lanelet2, procedural};

fn rig(name: &str, scale: u32) -> Rig {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../params/rigs/{name}.yaml"));
    let rig = Rig::load(&path).unwrap();
    let sizes: Vec<(u32, u32)> = rig
        .cameras
        .iter()
        .map(|c| (c.model.width / scale, c.model.height / scale))
        .collect();
    rig.resized(&sizes).unwrap()
}

fn sim(seed: u64, rig: &Rig) -> Simulator {
    Simulator::new(
        procedural::generate(seed, 80.0),
        rig,
        BevGrid::default(),
        0.5,
        seed,
        None,
    )
}

/// Max filter with a (2k+1)² square: cells within Chebyshev distance k of a set cell.
fn dilate(m: &[bool], rows: usize, cols: usize, k: usize) -> Vec<bool> {
    let mut tmp = vec![false; m.len()];
    for r in 0..rows {
        for c in 0..cols {
            let (a, b) = (c.saturating_sub(k), (c + k).min(cols - 1));
            tmp[r * cols + c] = (a..=b).any(|x| m[r * cols + x]);
        }
    }
    let mut out = vec![false; m.len()];
    for r in 0..rows {
        let (a, b) = (r.saturating_sub(k), (r + k).min(rows - 1));
        for c in 0..cols {
            out[r * cols + c] = (a..=b).any(|y| tmp[y * cols + c]);
        }
    }
    out
}

fn quantile(mut v: Vec<f64>, q: f64) -> f64 {
    assert!(!v.is_empty());
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// p90 luminance of divider/crossing cells over the median of class-0 cells 3–6 cells away,
/// with the ground truth shifted by (`dr`, `dc`) cells.
fn score(frames: &[SimFrame], rig: &Rig, dr: isize, dc: isize) -> f64 {
    let grid = BevGrid::default();
    let lut = IpmLut::build(rig, &grid, 0.0);
    let (rows, cols) = (grid.rows, grid.cols);
    let (mut fg, mut bg) = (Vec::new(), Vec::new());
    for f in frames {
        let views: Vec<_> = f
            .images
            .iter()
            .map(|i| {
                Some(RgbView {
                    width: i.width,
                    height: i.height,
                    data: &i.rgb,
                })
            })
            .collect();
        let ipm = lut.apply_rgb(&views).unwrap();
        let mut cls = vec![0u8; rows * cols];
        for r in 0..rows as isize {
            for c in 0..cols as isize {
                let (sr, sc) = (r - dr, c - dc);
                if sr >= 0 && sc >= 0 && (sr as usize) < rows && (sc as usize) < cols {
                    cls[r as usize * cols + c as usize] = f.gt[sr as usize * cols + sc as usize];
                }
            }
        }
        let lines: Vec<bool> = cls.iter().map(|&k| k == 1 || k == 2).collect();
        let near2 = dilate(&lines, rows, cols, 2);
        let near6 = dilate(&lines, rows, cols, 6);
        for i in 0..rows * cols {
            if ipm.mask[i] == 0 {
                continue;
            }
            let p = &ipm.rgb[i * 3..i * 3 + 3];
            let lum = 0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64;
            if lines[i] {
                fg.push(lum);
            } else if cls[i] == 0 && near6[i] && !near2[i] {
                bg.push(lum);
            }
        }
    }
    quantile(fg, 0.9) / quantile(bg, 0.5)
}

fn check_rig(name: &str) {
    let rig = rig(name, 4);
    check(name, &rig, sim(3, &rig));
}

/// The Karlsruhe Lanelet2 world (a real lane-level map) through `name`'s rig.
fn check_lanelet2(name: &str) {
    let rig = rig(name, 4);
    let map = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../params/osm/lanelet2_karlsruhe_mapping_example.osm");
    let world = lanelet2::load_world(&map, 3).unwrap();
    let s = Simulator::new(world, &rig, BevGrid::default(), 0.5, 3, None);
    check(&format!("{name}/lanelet2"), &rig, s);
}

fn check(name: &str, rig: &Rig, s: Simulator) {
    let rig = rig.clone();
    // Frames spread over the route, so straight roads, curves, junctions and crossings all count.
    let max = s.max_frames();
    let frames: Vec<SimFrame> = (0..6).map(|i| s.frame(i * (max - 1) / 5)).collect();
    let good = score(&frames, &rig, 0, 0);
    // 2 m diagonally: 10 cells of 0.15 m on each axis (2.1 m).
    let shifted = score(&frames, &rig, 10, 10);
    eprintln!(
        "{name}: score {good:.3}, shifted {shifted:.3}, ratio {:.3}",
        good / shifted
    );
    assert!(good >= 1.3, "{name}: score {good}");
    assert!(
        good >= 1.15 * shifted,
        "{name}: score {good} vs shifted {shifted}"
    );
}

#[test]
fn ground_truth_and_images_agree_nuscenes() {
    check_rig("nuscenes");
}

#[test]
fn ground_truth_and_images_agree_argoverse2() {
    check_rig("argoverse2");
}

#[test]
fn lanelet2_ground_truth_and_images_agree_nuscenes() {
    check_lanelet2("nuscenes");
}

#[test]
fn lanelet2_ground_truth_and_images_agree_argoverse2() {
    check_lanelet2("argoverse2");
}

#[test]
fn both_rigs_share_ground_truth_but_not_images() {
    let a = sim(5, &rig("nuscenes", 8));
    let b = sim(5, &rig("argoverse2", 8));
    let (fa, fb) = (a.frame(2), b.frame(2));
    assert_eq!(fa.gt, fb.gt);
    assert!(fa.gt.iter().filter(|&&k| k != 0).count() > 1000);
    assert_eq!(fa.elements, fb.elements);
    assert_eq!(fa.pose, fb.pose);
    assert_ne!(fa.images.len(), fb.images.len());
    assert_ne!(fa.images[0].rgb, fb.images[0].rgb);
}

#[test]
fn same_seed_same_bytes_other_seed_other_world() {
    let r = rig("nuscenes", 8);
    let (a, b) = (sim(11, &r).frame(1), sim(11, &r).frame(1));
    assert_eq!(a, b);
    let c = sim(12, &r).frame(1);
    assert_ne!(a.gt, c.gt);
    assert_ne!(a.images[1].rgb, c.images[1].rgb);
    let (wa, wc) = (
        procedural::generate(11, 80.0),
        procedural::generate(12, 80.0),
    );
    assert_ne!(wa.elements, wc.elements);
}
