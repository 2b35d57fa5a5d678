//! IPM inside the network: a fixed gather table ([`SparseIpm`], built by the geometric core from
//! the live rig) applied to feature maps as tensor ops, so gradients flow back to the
//! perspective branch while the table itself is never learned.

use burn::tensor::{Device, Int, Tensor, TensorData};

use crate::ipm::SparseIpm;

/// A batch of gather tables, one per sample, ready to apply to a [B, cams, C, h, w] tensor.
#[derive(Debug, Clone)]
pub struct BevGather {
    /// Flat indices into the [B · source_len] source, [B · K · cells].
    index: Tensor<1, Int>,
    /// Weights [1, B, K, cells].
    weight: Tensor<4>,
    batch: usize,
    taps: usize,
    rows: usize,
    cols: usize,
    source_len: usize,
}

impl BevGather {
    /// Uploads one table per sample (all for the same grid and source size).
    ///
    /// # Panics
    /// If the tables disagree in cells or source length, or `rows · cols` is not their cell
    /// count: they come from one rig and grid, so this is a programming error.
    pub fn new(tables: &[&SparseIpm], rows: usize, cols: usize, device: &Device) -> Self {
        assert!(!tables.is_empty(), "BevGather needs at least one table");
        let cells = rows * cols;
        let source_len = tables[0].source_len;
        for t in tables {
            assert!(
                t.cells == cells && t.source_len == source_len,
                "gather tables disagree: {}/{} cells, {}/{} source",
                t.cells,
                cells,
                t.source_len,
                source_len
            );
        }
        let taps = tables.iter().map(|t| t.taps).max().unwrap_or(1);
        let batch = tables.len();
        let mut index = vec![0i64; batch * taps * cells];
        let mut weight = vec![0f32; batch * taps * cells];
        for (b, t) in tables.iter().enumerate() {
            let offset = (b * source_len) as i64;
            for k in 0..t.taps {
                let dst = (b * taps + k) * cells;
                let src = k * cells;
                for i in 0..cells {
                    index[dst + i] = offset + i64::from(t.index[src + i]);
                    weight[dst + i] = t.weight[src + i];
                }
            }
            // Slots past this table's K stay weight 0 at index `offset`, which exists.
            for k in t.taps..taps {
                let dst = (b * taps + k) * cells;
                index[dst..dst + cells].fill(offset);
            }
        }
        Self {
            index: Tensor::from_data(TensorData::new(index, [batch * taps * cells]), device),
            weight: Tensor::from_data(TensorData::new(weight, [1, batch, taps, cells]), device),
            batch,
            taps,
            rows,
            cols,
            source_len,
        }
    }

    /// Output grid size (rows, cols).
    pub fn grid_size(&self) -> (usize, usize) {
        (self.rows, self.cols)
    }

    /// - input `maps`: [B, cams, C, h, w] with cams · h · w = the tables' source length
    /// - output: [B, C, rows, cols]
    pub fn apply(&self, maps: Tensor<5>) -> Tensor<4> {
        let [b, cams, c, h, w] = maps.dims();
        assert!(
            b == self.batch && cams * h * w == self.source_len,
            "BevGather built for batch {} and source {}, got batch {b} and {cams}×{h}×{w}",
            self.batch,
            self.source_len
        );
        let cells = self.rows * self.cols;
        let src = maps.permute([2, 0, 1, 3, 4]).reshape([c, b * cams * h * w]);
        let picked = src
            .select(1, self.index.clone())
            .reshape([c, b, self.taps, cells]);
        (picked * self.weight.clone())
            .sum_dim(2)
            .reshape([c, b, self.rows, self.cols])
            .swap_dims(0, 1)
    }

    /// The same tables on another device.
    pub fn to_device(&self, device: &Device) -> Self {
        Self {
            index: self.index.clone().to_device(device),
            weight: self.weight.clone().to_device(device),
            ..self.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Rig;
    use crate::grid::BevGrid;
    use crate::ipm::{IpmLut, MapView};
    use std::path::Path;

    fn nuscenes_at(w: u32, h: u32) -> Rig {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../params/rigs/nuscenes.yaml");
        let rig = Rig::load(&path).unwrap();
        let n = rig.cameras.len();
        rig.resized(&vec![(w, h); n]).unwrap()
    }

    #[test]
    fn tensor_gather_equals_feature_ipm() {
        let device = Device::default();
        let rig = nuscenes_at(22, 8);
        let grid = BevGrid::default().downsampled(8);
        let lut = IpmLut::build(&rig, &grid, 0.0);
        let present = vec![true; 6];
        let table = lut.sparse(&present);
        let gather = BevGather::new(&[&table, &table], grid.rows, grid.cols, &device);
        let maps = Tensor::<5>::random(
            [2, 6, 3, 8, 22],
            burn::tensor::Distribution::Default,
            &device,
        );
        let out = gather.apply(maps.clone());
        assert_eq!(out.dims(), [2, 3, grid.rows, grid.cols]);
        let data: Vec<f32> = maps.into_data().try_into_vec().unwrap();
        let got: Vec<f32> = out.into_data().try_into_vec().unwrap();
        // Sample 1, channel 2 against apply_maps on the same buffers.
        let plane = 8 * 22;
        let per_cam: Vec<Vec<f32>> = (0..6)
            .map(|k| {
                let start = ((6 + k) * 3) * plane;
                data[start..start + 3 * plane].to_vec()
            })
            .collect();
        let views: Vec<_> = per_cam
            .iter()
            .map(|d| {
                Some(MapView {
                    channels: 3,
                    height: 8,
                    width: 22,
                    data: d,
                })
            })
            .collect();
        let reference = lut.apply_maps(&views).unwrap();
        let n = grid.len();
        for cell in 0..n {
            let a = got[(3 + 2) * n + cell];
            let b = reference.data[2 * n + cell];
            assert!((a - b).abs() < 1e-5, "cell {cell}: {a} vs {b}");
        }
    }

    #[test]
    fn gradient_reaches_exactly_the_sampled_pixels() {
        // d(Σ out)/d(src) is the column sum of the table: nonzero only for pixels some cell
        // samples, and summing to the number of covered cells.
        let device = Device::default().autodiff();
        let rig = nuscenes_at(22, 8);
        let grid = BevGrid::default().downsampled(8);
        let lut = IpmLut::build(&rig, &grid, 0.0);
        let table = lut.sparse(&[true; 6]);
        let gather = BevGather::new(&[&table], grid.rows, grid.cols, &device);
        let maps = Tensor::<5>::ones([1, 6, 1, 8, 22], &device).require_grad();
        let out = gather.apply(maps.clone());
        let grads = out.sum().backward();
        let g: Vec<f32> = maps
            .grad(&grads)
            .unwrap()
            .into_data()
            .try_into_vec()
            .unwrap();
        let covered = table.count.iter().filter(|&&c| c > 0).count() as f32;
        let total: f32 = g.iter().sum();
        assert!((total - covered).abs() < 1e-2, "{total} vs {covered}");
        let mut expect = vec![0.0f32; table.source_len];
        for (i, w) in table.index.iter().zip(&table.weight) {
            expect[*i as usize] += w;
        }
        for (k, (a, b)) in g.iter().zip(&expect).enumerate() {
            assert!((a - b).abs() < 1e-4, "pixel {k}: {a} vs {b}");
        }
    }
}
