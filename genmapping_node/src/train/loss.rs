//! The three losses of DESIGN.md: `α1·CE(M_bev, GT) + α2·CE(M_pv, GT_pv) + α3·L1(mapIPM(p_pv),
//! 1 − p_bg(M_bev))` over valid cells (the last is Cross-View Map Learning).

use burn::tensor::activation::{log_softmax, softmax};
use burn::tensor::{Device, Int, Tensor, TensorData};

use super::data::Sample;
use crate::model::gather::BevGather;
use crate::model::network::{CLASSES, NetworkOutput, PV_CLASSES};

/// Weights of the loss terms and of the classes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LossWeights {
    /// α1, α2, α3 (paper: 1, 1, 0.1).
    pub alpha: [f32; 3],
    /// Per-class weights of the BEV cross-entropy (background, divider, ped_crossing,
    /// boundary): the thin classes cover a few percent of the grid, so they weigh more.
    pub bev_class: [f32; CLASSES],
    /// Weights of background and marking in the perspective cross-entropy.
    pub pv_class: [f32; PV_CLASSES],
}

impl Default for LossWeights {
    fn default() -> Self {
        Self {
            alpha: [1.0, 1.0, 0.1],
            bev_class: [1.0, 3.0, 3.0, 3.0],
            pv_class: [1.0, 3.0],
        }
    }
}

/// Targets of a batch, on the device.
#[derive(Debug, Clone)]
pub struct Targets {
    gt: Tensor<2, Int>,
    cell_weight: Tensor<2>,
    valid: Tensor<4>,
    pv_gt: Tensor<2, Int>,
    pv_weight: Tensor<2>,
    map_ipm: BevGather,
}

impl Targets {
    /// Uploads the targets of `batch` (all from one rig and config).
    pub fn new(batch: &[&Sample], w: &LossWeights, device: &Device) -> Self {
        let grid = batch[0].inputs.grid;
        let n = grid.len();
        let mut gt = Vec::with_capacity(batch.len() * n);
        let mut cell_weight = Vec::with_capacity(batch.len() * n);
        let mut valid = Vec::with_capacity(batch.len() * n);
        let mut pv_gt = Vec::new();
        let mut pv_weight = Vec::new();
        for s in batch {
            for (&g, &c) in s.gt.iter().zip(&s.inputs.count) {
                let v = f32::from(u8::from(c > 0));
                gt.push(i64::from(g.min(CLASSES as u8 - 1)));
                cell_weight.push(v * w.bev_class[usize::from(g.min(CLASSES as u8 - 1))]);
                valid.push(v);
            }
            let (iw, ih) = s.inputs.image_size;
            for (k, px) in s.pv_gt.chunks(iw * ih).enumerate() {
                let on = f32::from(u8::from(s.present.get(k).copied().unwrap_or(false)));
                for &p in px {
                    let p = p.min(1);
                    pv_gt.push(i64::from(p));
                    pv_weight.push(on * w.pv_class[usize::from(p)]);
                }
            }
        }
        let b = batch.len();
        let m = pv_gt.len() / b;
        let tables: Vec<_> = batch
            .iter()
            .map(|s| {
                s.inputs
                    .map_ipm
                    .as_ref()
                    .expect("training samples carry their CVML table")
            })
            .collect();
        Self {
            gt: Tensor::from_data(TensorData::new(gt, [b * n, 1]), device),
            cell_weight: Tensor::from_data(TensorData::new(cell_weight, [b * n, 1]), device),
            valid: Tensor::from_data(TensorData::new(valid, [b, 1, grid.rows, grid.cols]), device),
            pv_gt: Tensor::from_data(TensorData::new(pv_gt, [b * m, 1]), device),
            pv_weight: Tensor::from_data(TensorData::new(pv_weight, [b * m, 1]), device),
            map_ipm: BevGather::new(&tables, grid.rows, grid.cols, device),
        }
    }
}

/// The loss terms of one batch.
#[derive(Debug, Clone)]
pub struct Losses {
    /// α-weighted sum, the one to back-propagate.
    pub total: Tensor<1>,
    /// CE(M_bev, GT).
    pub bev: Tensor<1>,
    /// CE(M_pv, GT_pv), zero without the perspective branch.
    pub pv: Tensor<1>,
    /// CVML L1, zero without the perspective branch.
    pub cvml: Tensor<1>,
}

/// Weighted mean cross-entropy of `logits` [N, C] against `target` [N, 1].
fn weighted_ce(logits: Tensor<2>, target: Tensor<2, Int>, weight: Tensor<2>) -> Tensor<1> {
    let nll = log_softmax(logits, 1).gather(1, target).neg();
    let denom = weight.clone().sum().clamp_min(1e-6);
    (nll * weight).sum() / denom
}

/// The losses of `out` against `t`.
pub fn losses(out: &NetworkOutput, t: &Targets, w: &LossWeights) -> Losses {
    let [b, c, rows, cols] = out.logits.dims();
    let flat = out
        .logits
        .clone()
        .permute([0, 2, 3, 1])
        .reshape([b * rows * cols, c]);
    let bev = weighted_ce(flat, t.gt.clone(), t.cell_weight.clone());
    let device = out.logits.device();
    let (pv, cvml) = match &out.pv_logits {
        Some(pv_logits) => {
            let [pb, cams, pc, h, wd] = pv_logits.dims();
            let flat = pv_logits
                .clone()
                .permute([0, 1, 3, 4, 2])
                .reshape([pb * cams * h * wd, pc]);
            let pv = weighted_ce(flat, t.pv_gt.clone(), t.pv_weight.clone());
            // CVML: the perspective branch's marking probability, carried into BEV by map IPM,
            // against the BEV branch's probability of "not background".
            let p_pv = softmax(pv_logits.clone(), 2).narrow(2, 1, 1);
            let p_pv_bev = t.map_ipm.apply(p_pv);
            let p_fg = softmax(out.logits.clone(), 1).narrow(1, 0, 1).neg() + 1.0;
            let denom = t.valid.clone().sum().clamp_min(1e-6);
            let cvml = ((p_pv_bev - p_fg).abs() * t.valid.clone()).sum() / denom;
            (pv, cvml)
        }
        None => (Tensor::zeros([1], &device), Tensor::zeros([1], &device)),
    };
    let total = bev.clone() * w.alpha[0] + pv.clone() * w.alpha[1] + cvml.clone() * w.alpha[2];
    Losses {
        total,
        bev,
        pv,
        cvml,
    }
}
