//! What the network is fed, prepared in plain Rust from one frame: the IPM image, the camera
//! images at the config's size, the OSM raster and the gather tables of feature and map IPM.
//! Training and inference both come through here, so they see exactly the same inputs.

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use rayon::prelude::*;

use super::ModelError;
use super::config::{FEATURE_STRIDE, IpmNormalization, NetworkConfig};
use super::view::{PLACEMENT_STRIDE, placement};
use crate::geometry::Rig;
use crate::grid::BevGrid;
use crate::ipm::{IpmCache, IpmImage, RgbView, SparseIpm};
use crate::osm::OsmRaster;

/// Mean subtracted from every colour channel (values in [0, 1]).
pub const PIXEL_MEAN: f32 = 0.45;
/// Divisor after subtracting the mean.
pub const PIXEL_STD: f32 = 0.25;

/// Half-width in cells of the window of [`IpmNormalization::Local`] (±1.2 m on the 0.15 m
/// grid: wider than a lane marking or a curb's step, narrower than a lane).
pub const LOCAL_NORM_RADIUS: usize = 8;

/// Spread below which [`IpmNormalization::Local`] stops amplifying (flat asphalt would otherwise
/// become sensor noise at full contrast), in normalised units.
const LOCAL_NORM_FLOOR: f32 = 0.2;

/// The network's inputs for one frame, plain data.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameInputs {
    /// The BEV grid.
    pub grid: BevGrid,
    /// IPM image [3, rows, cols], normalized; 0 where no camera sees.
    pub ipm: Vec<f32>,
    /// Cameras that see each cell [rows, cols].
    pub count: Vec<u8>,
    /// OSM prior [rows, cols], 1 on road, else 0 (all 0 without a prior).
    pub osm: Vec<f32>,
    /// Camera images [cams, 3, h, w] at the config's size, normalized; 0 for a missing camera.
    pub images: Vec<f32>,
    /// Cameras in the rig.
    pub cameras: usize,
    /// Size of each image (width, height).
    pub image_size: (usize, usize),
    /// Gather table of feature IPM onto [`Self::feature_grid`]; for the camera-baked
    /// baseline, the placement of its camera-frame patches instead (see [`super::view`]).
    pub feature_ipm: SparseIpm,
    /// The grid `feature_ipm` maps onto: 1/8 of the grid for feature IPM, 1/4 for placement.
    pub feature_grid: BevGrid,
    /// Gather table of map IPM (config-size perspective maps → the full grid), for CVML.
    pub map_ipm: Option<SparseIpm>,
}

impl FrameInputs {
    /// Mirrors everything BEV top to bottom (y → −y), as Bidirectional Data Augmentation's
    /// flip does; the camera images are untouched, the tables see to their placement.
    pub fn flip_rows(&mut self) {
        let (rows, cols) = (self.grid.rows, self.grid.cols);
        flip_plane_rows(&mut self.ipm, rows, cols);
        flip_plane_rows(&mut self.count, rows, cols);
        flip_plane_rows(&mut self.osm, rows, cols);
        self.feature_ipm = self.feature_ipm.flip_rows(self.feature_grid.rows);
        if let Some(m) = &self.map_ipm {
            self.map_ipm = Some(m.flip_rows(rows));
        }
    }
}

/// Replaces every seen cell (`count` > 0) of each [rows, cols] plane of `planes` by its
/// difference from the mean of the seen cells within `radius`, over their spread (floored),
/// clamped to ±4; unseen cells stay 0.
pub fn local_normalize(planes: &mut [f32], count: &[u8], rows: usize, cols: usize, radius: usize) {
    // Summed-area tables, (rows+1) × (cols+1): of the seen cells once, then per plane of their
    // values and squares.
    let w = cols + 1;
    let table = |value: &dyn Fn(usize) -> f64| {
        let mut t = vec![0f64; (rows + 1) * w];
        for r in 0..rows {
            let mut run = 0f64;
            for c in 0..cols {
                if count[r * cols + c] > 0 {
                    run += value(r * cols + c);
                }
                t[(r + 1) * w + c + 1] = t[r * w + c + 1] + run;
            }
        }
        t
    };
    let sum = |t: &[f64], r0: usize, c0: usize, r1: usize, c1: usize| {
        t[r1 * w + c1] - t[r0 * w + c1] - t[r1 * w + c0] + t[r0 * w + c0]
    };
    let n = table(&|_| 1.0);
    let floor = f64::from(LOCAL_NORM_FLOOR);
    for plane in planes.chunks_mut(rows * cols) {
        let s = table(&|i| f64::from(plane[i]));
        let q = table(&|i| f64::from(plane[i]).powi(2));
        for r in 0..rows {
            let (r0, r1) = (r.saturating_sub(radius), (r + radius + 1).min(rows));
            for c in 0..cols {
                let i = r * cols + c;
                if count[i] == 0 {
                    plane[i] = 0.0;
                    continue;
                }
                let (c0, c1) = (c.saturating_sub(radius), (c + radius + 1).min(cols));
                let k = sum(&n, r0, c0, r1, c1);
                let mean = sum(&s, r0, c0, r1, c1) / k;
                let var = (sum(&q, r0, c0, r1, c1) / k - mean * mean).max(0.0);
                let spread = var.sqrt().max(floor);
                plane[i] = ((f64::from(plane[i]) - mean) / spread).clamp(-4.0, 4.0) as f32;
            }
        }
    }
}

/// Mirrors every [rows, cols] plane of a [.., rows, cols] buffer top to bottom.
pub fn flip_plane_rows<T: Copy>(data: &mut [T], rows: usize, cols: usize) {
    for plane in data.chunks_mut(rows * cols) {
        for r in 0..rows / 2 {
            let (top, bottom) = plane.split_at_mut((rows - 1 - r) * cols);
            top[r * cols..(r + 1) * cols].swap_with_slice(&mut bottom[..cols]);
        }
    }
}

/// The rig turned by `theta` about the vertical axis of `base_link`: its IPM shows the ground
/// rotated by `theta` (the rotation half of BiDA's forward augmentation).
pub fn rotate_rig(rig: &Rig, theta: f64) -> Rig {
    let turn = Isometry3::from_parts(
        nalgebra::Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta),
    );
    let mut out = rig.clone();
    for cam in &mut out.cameras {
        cam.base_link_from_camera = turn * cam.base_link_from_camera;
    }
    out
}

/// The look-up tables behind [`prepare`], kept between frames so a steady rig costs nothing.
#[derive(Debug, Default)]
pub struct InputTables {
    image: IpmCache,
    feature: IpmCache,
    map: IpmCache,
}

impl InputTables {
    /// Empty tables; the first frame builds them.
    pub fn new() -> Self {
        Self::default()
    }
}

/// Prepares one frame: `images` in rig order (`None`: missing camera), each at its camera's
/// size in `rig`; `osm` on the same grid. Also returns the IPM image (RGB8, before
/// normalisation) the inputs were made from: what the node shows on its debug topic.
#[allow(clippy::too_many_arguments)]
pub fn prepare(
    cfg: &NetworkConfig,
    grid: &BevGrid,
    plane_height: f64,
    rig: &Rig,
    images: &[Option<RgbView<'_>>],
    osm: Option<&OsmRaster>,
    tables: &mut InputTables,
    with_map_ipm: bool,
) -> Result<(FrameInputs, IpmImage), ModelError> {
    let n = rig.cameras.len();
    if images.len() != n {
        return Err(ModelError::Input(format!(
            "{} images for a rig of {n} cameras",
            images.len()
        )));
    }
    if n == 0 {
        return Err(ModelError::Input("the rig has no cameras".into()));
    }
    let cells = grid.len();
    // Image IPM at the cameras' own resolution.
    let ipm_img = tables
        .image
        .get(rig, grid, plane_height)
        .apply_rgb(images)?;
    let mut ipm = vec![0.0f32; 3 * cells];
    for cell in 0..cells {
        if ipm_img.count[cell] == 0 {
            continue;
        }
        for ch in 0..3 {
            ipm[ch * cells + cell] = normalize(ipm_img.rgb[cell * 3 + ch]);
        }
    }
    if cfg.ipm_normalization == IpmNormalization::Local {
        local_normalize(
            &mut ipm,
            &ipm_img.count,
            grid.rows,
            grid.cols,
            LOCAL_NORM_RADIUS,
        );
    }
    let osm_plane = match osm {
        Some(r) => {
            if r.grid != *grid {
                return Err(ModelError::Input(format!(
                    "OSM raster grid {}x{} differs from the model grid {}x{}",
                    r.grid.cols, r.grid.rows, grid.cols, grid.rows
                )));
            }
            r.data
                .iter()
                .map(|&v| if v > 0 { 1.0 } else { 0.0 })
                .collect()
        }
        None => vec![0.0; cells],
    };
    // Camera images at the config size.
    let (w, h) = (cfg.camera_width, cfg.camera_height);
    let mut cams = vec![0.0f32; n * 3 * h * w];
    let present: Vec<bool> = images.iter().map(Option::is_some).collect();
    // Cameras are independent: one task each.
    cams.par_chunks_mut(3 * h * w)
        .zip(images.par_iter())
        .for_each(|(out, img)| {
            if let Some(img) = img {
                resize_area(img, w, h, out);
            }
        });
    let small = rig
        .resized(&vec![(w as u32, h as u32); n])
        .map_err(|e| ModelError::Input(e.to_string()))?;
    let (feature_ipm, feature_grid) = match &cfg.mlp_view {
        None => {
            let (fw, fh) = (w / FEATURE_STRIDE, h / FEATURE_STRIDE);
            let feat_rig = small
                .resized(&vec![(fw as u32, fh as u32); n])
                .map_err(|e| ModelError::Input(e.to_string()))?;
            let fine = grid.downsampled(FEATURE_STRIDE);
            let table = tables
                .feature
                .get(&feat_rig, &fine, plane_height)
                .sparse(&present);
            (table, fine)
        }
        Some(m) => {
            let coarse = grid.downsampled(PLACEMENT_STRIDE);
            let table = placement(rig, &coarse, m.patch_rows, m.patch_cols, &present);
            (table, coarse)
        }
    };
    let map_ipm = with_map_ipm.then(|| tables.map.get(&small, grid, plane_height).sparse(&present));
    let inputs = FrameInputs {
        grid: *grid,
        ipm,
        count: ipm_img.count.clone(),
        osm: osm_plane,
        images: cams,
        cameras: n,
        image_size: (w, h),
        feature_ipm,
        feature_grid,
        map_ipm,
    };
    Ok((inputs, ipm_img))
}

fn normalize(v: u8) -> f32 {
    (f32::from(v) / 255.0 - PIXEL_MEAN) / PIXEL_STD
}

/// Area-averaging resize of an RGB8 image into a normalized [3, h, w] buffer: every output pixel is
/// the mean of the source pixels under it, so pixel centres follow the rule of docs/DESIGN.md,
/// Frames, `u′ = (u + 0.5)·s − 0.5` and nothing aliases when shrinking 1600×900 to 176×64.
pub fn resize_area(img: &RgbView<'_>, w: usize, h: usize, out: &mut [f32]) {
    let spans = |src: usize, dst: usize| -> Vec<(usize, usize)> {
        (0..dst)
            .map(|j| {
                let a = j * src / dst;
                let b = ((j + 1) * src).div_ceil(dst).max(a + 1).min(src);
                (a, b)
            })
            .collect()
    };
    let xs = spans(img.width, w);
    let ys = spans(img.height, h);
    let plane = w * h;
    let stride = img.width * 3;
    // Sums over each output row's source rows first, a contiguous loop the compiler
    // vectorises, then over each output pixel's columns of that sum: the scalar per-pixel
    // loop over every source pixel was most of the input preparation at 1600×900.
    let mut sums = vec![0u32; stride];
    for (oy, &(y0, y1)) in ys.iter().enumerate() {
        sums.fill(0);
        for row in img.data[y0 * stride..y1 * stride].chunks_exact(stride) {
            for (s, &v) in sums.iter_mut().zip(row) {
                *s += u32::from(v);
            }
        }
        for (ox, &(x0, x1)) in xs.iter().enumerate() {
            let mut acc = [0u32; 3];
            for px in sums[x0 * 3..x1 * 3].chunks_exact(3) {
                acc[0] += px[0];
                acc[1] += px[1];
                acc[2] += px[2];
            }
            let inv = 1.0 / (255.0 * ((y1 - y0) * (x1 - x0)) as f32);
            for ch in 0..3 {
                out[ch * plane + oy * w + ox] = (acc[ch] as f32 * inv - PIXEL_MEAN) / PIXEL_STD;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn rig() -> Rig {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../params/rigs/nuscenes.yaml");
        Rig::load(&path).unwrap()
    }

    #[test]
    fn local_normalisation_keeps_markings_and_drops_exposure() {
        let (rows, cols) = (40, 60);
        // Grey road with a bright line at column 30; the right quarter unseen.
        let road = |gain: f32, offset: f32| -> Vec<f32> {
            (0..rows * cols)
                .map(|i| if i % cols == 30 { 2.0 } else { 0.2 } * gain + offset)
                .collect()
        };
        let count: Vec<u8> = (0..rows * cols).map(|i| u8::from(i % cols < 45)).collect();
        let mut a = road(1.0, 0.0);
        local_normalize(&mut a, &count, rows, cols, LOCAL_NORM_RADIUS);
        let at = |p: &[f32], r: usize, c: usize| p[r * cols + c];
        assert!(at(&a, 20, 30) > 2.0, "{}", at(&a, 20, 30));
        assert!(at(&a, 20, 29) < 0.0);
        // Far from the line the road is flat: nothing.
        assert_eq!(at(&a, 20, 5), 0.0);
        assert_eq!(at(&a, 20, 50), 0.0);
        // A brighter exposure (offset) changes nothing; a gain, nothing above the floor.
        let mut b = road(1.0, 1.5);
        local_normalize(&mut b, &count, rows, cols, LOCAL_NORM_RADIUS);
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-4));
        let mut c = road(3.0, -0.5);
        local_normalize(&mut c, &count, rows, cols, LOCAL_NORM_RADIUS);
        assert!((at(&a, 20, 30) - at(&c, 20, 30)).abs() < 1e-3);
    }

    #[test]
    fn area_resize_is_the_mean_over_each_output_pixels_source_block() {
        // Sizes that divide neither way, so the spans overlap and differ in length.
        let (sw, sh, w, h) = (37, 23, 5, 4);
        let data: Vec<u8> = (0..sw * sh * 3).map(|i| (i * 97 % 256) as u8).collect();
        let view = RgbView {
            width: sw,
            height: sh,
            data: &data,
        };
        let mut out = vec![0.0; 3 * w * h];
        resize_area(&view, w, h, &mut out);
        let span = |j: usize, src: usize, dst: usize| {
            let a = j * src / dst;
            (a, ((j + 1) * src).div_ceil(dst).max(a + 1).min(src))
        };
        for oy in 0..h {
            for ox in 0..w {
                let ((y0, y1), (x0, x1)) = (span(oy, sh, h), span(ox, sw, w));
                for ch in 0..3 {
                    let mut sum = 0.0f64;
                    for y in y0..y1 {
                        for x in x0..x1 {
                            sum += f64::from(data[(y * sw + x) * 3 + ch]);
                        }
                    }
                    let mean = sum / (255.0 * ((y1 - y0) * (x1 - x0)) as f64);
                    let want = (mean as f32 - PIXEL_MEAN) / PIXEL_STD;
                    let got = out[ch * w * h + oy * w + ox];
                    assert!(
                        (got - want).abs() < 1e-5,
                        "({ox}, {oy}, {ch}): {got} vs {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn area_resize_averages_blocks() {
        // 4×2 image, left half 0, right half 255 → 2×1 image [0, 255] before normalization.
        let mut data = vec![0u8; 4 * 2 * 3];
        for y in 0..2 {
            for x in 2..4 {
                for c in 0..3 {
                    data[(y * 4 + x) * 3 + c] = 255;
                }
            }
        }
        let view = RgbView {
            width: 4,
            height: 2,
            data: &data,
        };
        let mut out = vec![0.0; 3 * 2];
        resize_area(&view, 2, 1, &mut out);
        let lo = (0.0 - PIXEL_MEAN) / PIXEL_STD;
        let hi = (1.0 - PIXEL_MEAN) / PIXEL_STD;
        for c in 0..3 {
            assert!((out[c * 2] - lo).abs() < 1e-6);
            assert!((out[c * 2 + 1] - hi).abs() < 1e-6);
        }
    }

    #[test]
    fn flipping_twice_is_the_identity_and_mirrors_rows() {
        let mut v: Vec<u32> = (0..2 * 3 * 4).collect();
        let orig = v.clone();
        flip_plane_rows(&mut v, 3, 4);
        assert_eq!(&v[0..4], &orig[8..12]);
        assert_eq!(&v[12..16], &orig[20..24]);
        flip_plane_rows(&mut v, 3, 4);
        assert_eq!(v, orig);
    }

    #[test]
    fn rotating_the_rig_rotates_the_footprint() {
        // A quarter turn maps the front camera's cells (x > 0, y ≈ 0) to the left (y > 0).
        let rig = rig();
        let grid = BevGrid::default();
        let turned = rotate_rig(&rig, std::f64::consts::FRAC_PI_2);
        let lut = crate::ipm::IpmLut::build(&turned, &grid, 0.0);
        let front = rig
            .cameras
            .iter()
            .position(|c| c.model.name == "CAM_FRONT")
            .unwrap();
        let mut present = vec![false; rig.cameras.len()];
        present[front] = true;
        let t = lut.sparse(&present);
        let (mut sy, mut sx, mut k) = (0.0, 0.0, 0.0);
        for r in 0..grid.rows {
            for c in 0..grid.cols {
                if t.count[r * grid.cols + c] > 0 {
                    let (x, y) = grid.cell_center(r, c);
                    sx += x;
                    sy += y;
                    k += 1.0;
                }
            }
        }
        assert!(k > 100.0);
        assert!(
            sy / k > 5.0 && (sx / k).abs() < 3.0,
            "mean {} {}",
            sx / k,
            sy / k
        );
    }

    #[test]
    fn prepare_checks_counts_and_marks_missing_cameras() {
        let rig = rig();
        let cfg = NetworkConfig::named("lite").unwrap();
        let grid = BevGrid::default();
        let mut tables = InputTables::new();
        let img = vec![128u8; 1600 * 900 * 3];
        let view = RgbView {
            width: 1600,
            height: 900,
            data: &img,
        };
        let mut images = vec![Some(view); 6];
        images[2] = None;
        let (inp, _) = prepare(&cfg, &grid, 0.0, &rig, &images, None, &mut tables, true).unwrap();
        assert_eq!(inp.images.len(), 6 * 3 * 64 * 176);
        let plane = 3 * 64 * 176;
        assert!(inp.images[2 * plane..3 * plane].iter().all(|&v| v == 0.0));
        assert!(inp.images[..plane].iter().all(|&v| v != 0.0));
        assert_eq!(inp.feature_ipm.cells, 25 * 50);
        assert_eq!(inp.map_ipm.as_ref().unwrap().cells, grid.len());
        let err = prepare(
            &cfg,
            &grid,
            0.0,
            &rig,
            &images[..5],
            None,
            &mut tables,
            false,
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("5 images"), "{err}");
    }
}
