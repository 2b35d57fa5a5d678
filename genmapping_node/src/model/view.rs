//! The camera-baked baseline's view transform (HDMapNet's "neural view transformer"):
//! a shared MLP maps each camera's flattened perspective features to a BEV patch in front of
//! that camera, and the patches are placed into the ego grid with the cameras' extrinsics.
//! The intrinsics enter only through what the MLP learned, which is what GenMapping's IPM
//! avoids; this module exists to measure that difference.

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::Device;
use burn::tensor::Tensor;
use burn::tensor::activation::relu;

use super::ModelError;
use super::config::MlpViewConfig;
use super::gather::BevGather;
use super::perspective::PerspectiveBranch;
use crate::geometry::Rig;
use crate::grid::BevGrid;
use crate::ipm::SparseIpm;

/// Stride (in grid cells) of the BEV the baseline's patches are placed onto.
pub const PLACEMENT_STRIDE: usize = 4;

/// The baseline's perspective encoder and view MLP.
#[derive(Module, Debug)]
pub struct MlpView {
    /// ERFNet over every camera (the same branch GenMapping uses).
    pub branch: PerspectiveBranch,
    /// Flattened feature map (h·w) → hidden, shared by cameras and channels.
    pub fc1: Linear,
    /// Hidden → the camera-frame patch (rows · cols).
    pub fc2: Linear,
    /// Perspective channels → the principal branch's width.
    pub embed: Linear,
    /// Patch rows (forward).
    pub patch_rows: usize,
    /// Patch columns (lateral).
    pub patch_cols: usize,
}

impl MlpViewConfig {
    /// A view transform with fresh weights over `branch`'s feature maps of `feature_len` = h·w
    /// cells with `channels` channels, giving `dim` channels.
    pub fn init(
        &self,
        branch: PerspectiveBranch,
        feature_len: usize,
        channels: usize,
        dim: usize,
        device: &Device,
    ) -> MlpView {
        let cfg = self;
        MlpView {
            branch,
            fc1: LinearConfig::new(feature_len, cfg.hidden).init(device),
            fc2: LinearConfig::new(cfg.hidden, cfg.patch_rows * cfg.patch_cols).init(device),
            embed: LinearConfig::new(channels, dim).init(device),
            patch_rows: cfg.patch_rows,
            patch_cols: cfg.patch_cols,
        }
    }
}

impl MlpView {
    /// - `images`: [B, cams, 3, h, w]; `placement`: the rig's [`placement`] table as a gather
    /// - returns the placed BEV features [B, C, rows, cols] on the placement grid, and with
    ///   `pv_logits` the perspective branch's `M_pv` logits (training needs them, inference not)
    ///
    /// # Errors
    /// As [`PerspectiveBranch::encode`].
    pub fn forward(
        &self,
        images: Tensor<5>,
        placement: &BevGather,
        pv_logits: bool,
    ) -> Result<(Tensor<4>, Option<Tensor<5>>), ModelError> {
        let features = self.branch.encode(images)?;
        let logits = pv_logits.then(|| self.branch.decode(features.clone()));
        let [b, cams, c, h, w] = features.dims();
        let flat = features.reshape([b * cams * c, h * w]);
        let patch = relu(self.fc2.forward(relu(self.fc1.forward(flat))));
        let patch = patch.reshape([b, cams, c, self.patch_rows, self.patch_cols]);
        Ok((placement.apply(patch), logits))
    }
}

/// The placement table: for every cell of `grid`, bilinear taps into the camera-frame patches
/// (`[cams, patch_rows, patch_cols]`, concatenated) of the cameras whose patch covers it,
/// averaged over those cameras. A patch starts at the camera's ground point and extends
/// `patch_rows` cells along the camera's heading and `patch_cols / 2` cells to either side; it
/// uses the extrinsics only. Cameras marked absent in `present` are left out.
pub fn placement(
    rig: &Rig,
    grid: &BevGrid,
    patch_rows: usize,
    patch_cols: usize,
    present: &[bool],
) -> SparseIpm {
    let cells = grid.len();
    let patch = patch_rows * patch_cols;
    let res = grid.resolution;
    // Per camera: ground position, heading (forward) and its right-hand lateral axis.
    let frames: Vec<Option<([f64; 2], [f64; 2])>> = rig
        .cameras
        .iter()
        .enumerate()
        .map(|(k, cam)| {
            if !present.get(k).copied().unwrap_or(true) {
                return None;
            }
            let z = cam.base_link_from_camera.rotation * nalgebra::Vector3::z();
            let norm = z.x.hypot(z.y);
            // A camera looking straight down has no heading; its patch would be arbitrary.
            (norm > 1e-6).then(|| {
                let p = cam.position();
                ([p.x, p.y], [z.x / norm, z.y / norm])
            })
        })
        .collect();
    let mut taps_of: Vec<Vec<(u32, f32)>> = vec![Vec::new(); cells];
    let mut count = vec![0u8; cells];
    for row in 0..grid.rows {
        for col in 0..grid.cols {
            let (x, y) = grid.cell_center(row, col);
            let cell = row * grid.cols + col;
            let mut seen = Vec::new();
            for (k, f) in frames.iter().enumerate() {
                let Some((origin, fwd)) = f else { continue };
                let (dx, dy) = (x - origin[0], y - origin[1]);
                let forward = dx * fwd[0] + dy * fwd[1];
                // Right of the heading: (fwd.y, −fwd.x) in a z-up frame.
                let right = dx * fwd[1] - dy * fwd[0];
                // Continuous patch coordinates of the cell centre (patch cell centres at i+0.5).
                let fi = forward / res - 0.5;
                let fj = right / res + patch_cols as f64 / 2.0 - 0.5;
                if !(0.0..=(patch_rows - 1) as f64).contains(&fi)
                    || !(0.0..=(patch_cols - 1) as f64).contains(&fj)
                {
                    continue;
                }
                let (i0, j0) = (fi.floor() as usize, fj.floor() as usize);
                let (ti, tj) = (fi - i0 as f64, fj - j0 as f64);
                let (i1, j1) = ((i0 + 1).min(patch_rows - 1), (j0 + 1).min(patch_cols - 1));
                let base = k * patch;
                let idx = |i: usize, j: usize| (base + i * patch_cols + j) as u32;
                seen.push([
                    (idx(i0, j0), (1.0 - ti) * (1.0 - tj)),
                    (idx(i0, j1), (1.0 - ti) * tj),
                    (idx(i1, j0), ti * (1.0 - tj)),
                    (idx(i1, j1), ti * tj),
                ]);
            }
            let n = seen.len();
            count[cell] = u8::try_from(n).unwrap_or(u8::MAX);
            for taps in seen {
                for (i, w) in taps {
                    taps_of[cell].push((i, (w / n as f64) as f32));
                }
            }
        }
    }
    let taps = taps_of.iter().map(Vec::len).max().unwrap_or(0).max(1);
    let mut index = vec![0u32; taps * cells];
    let mut weight = vec![0f32; taps * cells];
    for (cell, list) in taps_of.iter().enumerate() {
        for (k, &(i, w)) in list.iter().enumerate() {
            index[k * cells + cell] = i;
            weight[k * cells + cell] = w;
        }
    }
    SparseIpm {
        cells,
        taps,
        source_len: rig.cameras.len() * patch,
        index,
        weight,
        count,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn rig(name: &str) -> Rig {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../params/rigs/{name}.yaml"));
        Rig::load(&path).unwrap()
    }

    fn at(t: &SparseIpm, grid: &BevGrid, x: f64, y: f64) -> Vec<(u32, f32)> {
        let (r, c) = grid.cell_of(x, y).unwrap();
        let cell = r * grid.cols + c;
        (0..t.taps)
            .map(|k| (t.index[k * t.cells + cell], t.weight[k * t.cells + cell]))
            .filter(|&(_, w)| w > 0.0)
            .collect()
    }

    #[test]
    fn every_seen_cell_sums_to_one_and_cells_ahead_use_the_front_camera() {
        let rig = rig("nuscenes");
        let grid = BevGrid::default().downsampled(PLACEMENT_STRIDE);
        let n = rig.cameras.len();
        let t = placement(&rig, &grid, 50, 50, &vec![true; n]);
        assert_eq!(t.cells, grid.len());
        assert_eq!(t.source_len, n * 2500);
        for cell in 0..t.cells {
            let s: f32 = (0..t.taps).map(|k| t.weight[k * t.cells + cell]).sum();
            if t.count[cell] > 0 {
                assert!((s - 1.0).abs() < 1e-5, "cell {cell}: weights sum to {s}");
            } else {
                assert_eq!(s, 0.0);
            }
        }
        // 20 m straight ahead: the front camera's patch, near its centre column and about
        // 20 m − the camera's x along its rows.
        let front = rig
            .cameras
            .iter()
            .position(|c| c.model.name == "CAM_FRONT")
            .unwrap();
        let taps = at(&t, &grid, 20.0, 0.0);
        let from_front: Vec<_> = taps
            .iter()
            .filter(|(i, _)| *i as usize / 2500 == front)
            .collect();
        assert!(!from_front.is_empty(), "{taps:?}");
        let cam_x = rig.cameras[front].position().x;
        for &&(i, _) in &from_front {
            let (r, c) = ((i as usize % 2500) / 50, i as usize % 50);
            let expect_row = (20.0 - cam_x) / grid.resolution;
            assert!(
                (r as f64 - expect_row).abs() <= 2.0,
                "row {r} vs {expect_row}"
            );
            assert!((c as i64 - 25).abs() <= 2, "col {c}");
        }
    }

    #[test]
    fn uses_the_extrinsics_only_and_skips_absent_cameras() {
        let rig0 = rig("nuscenes");
        let grid = BevGrid::default().downsampled(PLACEMENT_STRIDE);
        let n = rig0.cameras.len();
        let all = vec![true; n];
        let t0 = placement(&rig0, &grid, 50, 50, &all);
        // Other intrinsics (half the image size): the same table.
        let small = rig0.resized(&vec![(400, 225); n]).unwrap();
        assert_eq!(placement(&small, &grid, 50, 50, &all), t0);
        // A camera turned about z: a different table.
        let turned = super::super::input::rotate_rig(&rig0, 0.3);
        assert_ne!(placement(&turned, &grid, 50, 50, &all), t0);
        // Camera 0 absent: nothing indexes its patch.
        let mut some = all.clone();
        some[0] = false;
        let t = placement(&rig0, &grid, 50, 50, &some);
        for k in 0..t.taps {
            for cell in 0..t.cells {
                if t.weight[k * t.cells + cell] > 0.0 {
                    assert!(t.index[k * t.cells + cell] as usize >= 2500);
                }
            }
        }
    }
}
