//! The losses of docs/DESIGN.md (Network): `α1·CE(M_bev, GT) + α2·CE(M_pv, GT_pv) +
//! α3·L1(mapIPM(p_pv), 1 − p_bg(M_bev))` over valid cells (the last is Cross-View Map Learning),
//! plus `α4·BCE(drivable logits, drivable area)` for a network with the drivable head.

use burn::tensor::activation::{log_sigmoid, log_softmax, softmax};
use burn::tensor::{Device, Int, Tensor, TensorData};

use super::data::Sample;
use crate::classes::NUM_CLASSES;
use crate::model::gather::BevGather;
use crate::model::network::{NetworkOutput, PV_CLASSES};

/// Weights of the loss terms and of the classes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LossWeights {
    /// α1, α2, α3 (paper: 1, 1, 0.1).
    pub alpha: [f32; 3],
    /// α4, the drivable-area term's weight.
    pub drivable: f32,
    /// Per-class weights of the BEV cross-entropy (background, divider, ped_crossing,
    /// boundary): the thin classes cover a few percent of the grid, so they weigh more.
    pub bev_class: [f32; NUM_CLASSES],
    /// Weights of background and marking in the perspective cross-entropy.
    pub pv_class: [f32; PV_CLASSES],
}

impl Default for LossWeights {
    fn default() -> Self {
        Self {
            alpha: [1.0, 1.0, 0.1],
            drivable: 1.0,
            bev_class: [1.0, 3.0, 3.0, 3.0],
            pv_class: [1.0, 3.0],
        }
    }
}

/// Targets of a batch, on the device.
#[derive(Debug, Clone)]
pub struct Targets {
    gt: Tensor<2, Int>,
    /// Per cell, the classes its label allows ([N, C] of 0/1), when some sample's dataset
    /// leaves a class unlabelled; `None`: every label names exactly one class.
    allowed: Option<Tensor<2>>,
    cell_weight: Tensor<2>,
    valid: Tensor<4>,
    pv_gt: Tensor<2, Int>,
    pv_weight: Tensor<2>,
    map_ipm: BevGather,
    /// Drivable target and weight per cell ([B, 1, rows, cols] each), when a sample has one.
    drivable: Option<(Tensor<4>, Tensor<4>)>,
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
        let partial = batch.iter().any(|s| s.labelled.contains(&false));
        let mut allowed = Vec::new();
        let any_drivable = batch.iter().any(|s| s.drivable.is_some());
        let mut drivable = Vec::new();
        let mut drivable_weight = Vec::new();
        for s in batch {
            if any_drivable {
                // Seen cells of known drivability; a sample without the plane weighs nothing.
                for (i, &c) in s.inputs.count.iter().enumerate() {
                    let d = s.drivable.as_ref().and_then(|d| d.get(i).copied());
                    let known = matches!(d, Some(0 | 1)) && c > 0;
                    drivable.push(f32::from(u8::from(d == Some(1))));
                    drivable_weight.push(f32::from(u8::from(known)));
                }
            }
            for (&g, &c) in s.gt.iter().zip(&s.inputs.count) {
                // Unlabelled cells (and anything that is not a class id) weigh nothing.
                let known = usize::from(g) < NUM_CLASSES;
                let v = f32::from(u8::from(c > 0 && known));
                let class = if known { usize::from(g) } else { 0 };
                gt.push(class as i64);
                cell_weight.push(v * w.bev_class[class]);
                valid.push(f32::from(u8::from(c > 0)));
                if partial {
                    // Background of a dataset that leaves classes out: background or any of them.
                    allowed.extend((0..NUM_CLASSES).map(|k| {
                        let open = class == 0 && k > 0 && !s.labelled[k - 1];
                        f32::from(u8::from(k == class || open))
                    }));
                }
            }
            let (iw, ih) = s.inputs.image_size;
            // A background pixel of such a dataset may be marking of an unlabelled class.
            let bg_known = !s.labelled.contains(&false);
            for (k, px) in s.pv_gt.chunks(iw * ih).enumerate() {
                let on = f32::from(u8::from(s.present.get(k).copied().unwrap_or(false)));
                for &p in px {
                    let (target, weight) = match p {
                        0 if bg_known => (0, w.pv_class[0]),
                        1..=3 => (1, w.pv_class[1]),
                        _ => (0, 0.0),
                    };
                    pv_gt.push(target);
                    pv_weight.push(on * weight);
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
            allowed: partial
                .then(|| Tensor::from_data(TensorData::new(allowed, [b * n, NUM_CLASSES]), device)),
            gt: Tensor::from_data(TensorData::new(gt, [b * n, 1]), device),
            cell_weight: Tensor::from_data(TensorData::new(cell_weight, [b * n, 1]), device),
            valid: Tensor::from_data(TensorData::new(valid, [b, 1, grid.rows, grid.cols]), device),
            pv_gt: Tensor::from_data(TensorData::new(pv_gt, [b * m, 1]), device),
            pv_weight: Tensor::from_data(TensorData::new(pv_weight, [b * m, 1]), device),
            map_ipm: BevGather::new(&tables, grid.rows, grid.cols, device),
            drivable: any_drivable.then(|| {
                let shape = [b, 1, grid.rows, grid.cols];
                (
                    Tensor::from_data(TensorData::new(drivable, shape), device),
                    Tensor::from_data(TensorData::new(drivable_weight, shape), device),
                )
            }),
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
    /// BCE of the drivable head, zero without the head or a drivable target.
    pub drivable: Tensor<1>,
}

/// Weighted mean cross-entropy of `logits` [N, C] against `target` [N, 1].
fn weighted_ce(logits: Tensor<2>, target: Tensor<2, Int>, weight: Tensor<2>) -> Tensor<1> {
    let nll = log_softmax(logits, 1).gather(1, target).neg();
    let denom = weight.clone().sum().clamp_min(1e-6);
    (nll * weight).sum() / denom
}

/// Weighted mean of −log Σ_{allowed} p over cells whose label allows a set of classes
/// (`allowed` [N, C] of 0/1): the cross-entropy of a label known only up to that set. With one
/// allowed class per cell it is [`weighted_ce`].
fn weighted_set_ce(logits: Tensor<2>, allowed: Tensor<2>, weight: Tensor<2>) -> Tensor<1> {
    // Disallowed classes pushed far below the rest: exp(−1e4) vanishes in f32.
    let masked = log_softmax(logits, 1) + (allowed - 1.0) * 1e4;
    let m = masked.clone().max_dim(1);
    let lse = (masked - m.clone()).exp().sum_dim(1).log() + m;
    let denom = weight.clone().sum().clamp_min(1e-6);
    (lse.neg() * weight).sum() / denom
}

/// Weighted mean binary cross-entropy of logits `z` against targets `y` in {0, 1}.
fn weighted_bce<const D: usize>(z: Tensor<D>, y: Tensor<D>, weight: Tensor<D>) -> Tensor<1> {
    // −[y·log σ(z) + (1 − y)·log σ(−z)], in the stable log-sigmoid form.
    let bce = (y.clone() * log_sigmoid(z.clone()) + (y.neg() + 1.0) * log_sigmoid(z.neg())).neg();
    let denom = weight.clone().sum().clamp_min(1e-6);
    (bce * weight).sum() / denom
}

/// The losses of `out` against `t`.
pub fn losses(out: &NetworkOutput, t: &Targets, w: &LossWeights) -> Losses {
    let [b, c, rows, cols] = out.logits.dims();
    let flat = out
        .logits
        .clone()
        .permute([0, 2, 3, 1])
        .reshape([b * rows * cols, c]);
    let bev = match &t.allowed {
        Some(allowed) => weighted_set_ce(flat, allowed.clone(), t.cell_weight.clone()),
        None => weighted_ce(flat, t.gt.clone(), t.cell_weight.clone()),
    };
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
    let drivable = match (&out.drivable_logits, &t.drivable) {
        (Some(z), Some((y, weight))) => weighted_bce(z.clone(), y.clone(), weight.clone()),
        _ => Tensor::zeros([1], &device),
    };
    let total = bev.clone() * w.alpha[0]
        + pv.clone() * w.alpha[1]
        + cvml.clone() * w.alpha[2]
        + drivable.clone() * w.drivable;
    Losses {
        total,
        bev,
        pv,
        cvml,
        drivable,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn logits(device: &Device) -> Tensor<2> {
        Tensor::from_data(
            TensorData::new(vec![2.0f32, 0.5, -1.0, 0.0, 0.1, 1.5, 0.3, -0.4], [2, 4]),
            device,
        )
    }

    fn probs(row: &[f32]) -> Vec<f32> {
        let m = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let e: Vec<f32> = row.iter().map(|v| (v - m).exp()).collect();
        let s: f32 = e.iter().sum();
        e.iter().map(|v| v / s).collect()
    }

    #[test]
    fn set_cross_entropy_is_the_cross_entropy_of_one_class_and_of_a_set_its_sum() {
        let device = Device::flex();
        let weight = Tensor::from_data(TensorData::new(vec![1.0f32, 3.0], [2, 1]), &device);
        // One allowed class per row: the plain weighted cross-entropy.
        let target = Tensor::from_data(TensorData::new(vec![0i64, 2], [2, 1]), &device);
        let one = Tensor::from_data(
            TensorData::new(vec![1.0f32, 0., 0., 0., 0., 0., 1., 0.], [2, 4]),
            &device,
        );
        let a: f32 = weighted_ce(logits(&device), target, weight.clone()).into_scalar();
        let b: f32 = weighted_set_ce(logits(&device), one, weight.clone()).into_scalar();
        assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        // Row 0 allows background or ped_crossing (an unlabelled class), row 1 boundary.
        let set = Tensor::from_data(
            TensorData::new(vec![1.0f32, 0., 1., 0., 0., 0., 0., 1.], [2, 4]),
            &device,
        );
        let got: f32 = weighted_set_ce(logits(&device), set, weight).into_scalar();
        let p0 = probs(&[2.0, 0.5, -1.0, 0.0]);
        let p1 = probs(&[0.1, 1.5, 0.3, -0.4]);
        let want = (-(p0[0] + p0[2]).ln() * 1.0 - p1[3].ln() * 3.0) / 4.0;
        assert!((got - want).abs() < 1e-5, "{got} vs {want}");
    }

    #[test]
    fn binary_cross_entropy_is_its_definition_even_for_huge_logits() {
        let device = Device::flex();
        let t = |v: Vec<f32>| Tensor::<2>::from_data(TensorData::new(v, [1, 4]), &device);
        let z = [2.0f32, -1.0, 300.0, -300.0];
        let y = [1.0f32, 1.0, 0.0, 0.0];
        let w = [1.0f32, 2.0, 0.5, 0.0];
        let got: f32 = weighted_bce(t(z.to_vec()), t(y.to_vec()), t(w.to_vec())).into_scalar();
        // log(1 + e^x) without overflow.
        let softplus = |x: f32| x.max(0.0) + (-x.abs()).exp().ln_1p();
        let want = (softplus(-2.0) + 2.0 * softplus(1.0) + 0.5 * softplus(300.0)) / 3.5;
        assert!(
            got.is_finite() && (got - want).abs() < 1e-3,
            "{got} vs {want}"
        );
    }
}
