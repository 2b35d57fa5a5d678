//! The last ×4 patch expansion, its LayerNorm and the class head fused into one host pass for
//! inference: per stride-4 cell, the 16 sub-pixels' features are formed, normalized and
//! classified in registers and written straight into the [B, 4, rows, cols] logits. As Burn
//! ops the same step costs 24–31 ms of a `lite` frame (a 24 → 384 GEMM with K = 24, two full
//! passes of LayerNorm over 2.2 M values, a GEMM with N = 4 and the pixel shuffle; timed laps
//! on a 2-core machine).
//! Training keeps the Burn ops, which autodiff differentiates; tests hold the two equal.

use rayon::prelude::*;

/// Weights of the fused head, in Burn's layouts (`Linear` weights are `[in, out]`).
#[derive(Debug, Clone, Copy)]
pub struct HeadWeights<'a> {
    /// Channels C of the stride-4 features (and of each sub-pixel).
    pub channels: usize,
    /// Upsampling factor p.
    pub factor: usize,
    /// Output classes.
    pub classes: usize,
    /// Expansion C → p²·C, `[C, p²·C]`; sub-pixel (py, px) is the slice `(py·p + px)·C..`.
    pub expand: &'a [f32],
    /// LayerNorm scale, `[C]`.
    pub gamma: &'a [f32],
    /// LayerNorm shift, `[C]`.
    pub beta: &'a [f32],
    /// LayerNorm ε.
    pub epsilon: f32,
    /// Class head, `[C, classes]`.
    pub head: &'a [f32],
    /// Class bias, `[classes]`.
    pub bias: &'a [f32],
}

/// Logits `[B, classes, H·p, W·p]` of channels-last features `x` `[B, H, W, C]`.
///
/// # Panics
/// If a buffer does not fit the sizes: the caller reads them from one network.
pub fn head_forward(x: &[f32], batch: usize, h: usize, w: usize, hw: &HeadWeights<'_>) -> Vec<f32> {
    let (c, p, k) = (hw.channels, hw.factor, hw.classes);
    let q = p * p;
    assert!(
        x.len() == batch * h * w * c
            && hw.expand.len() == c * q * c
            && hw.gamma.len() == c
            && hw.beta.len() == c
            && hw.head.len() == c * k
            && hw.bias.len() == k,
        "fused head: buffers do not fit B {batch}, {h}×{w}, C {c}, p {p}, classes {k}"
    );
    let (rows, cols) = (h * p, w * p);
    let mut out = vec![0.0f32; batch * k * rows * cols];
    if out.is_empty() {
        return out;
    }
    let folded = Folded::new(hw);
    // One task per (batch, stride-4 row): it owns output rows hh·p .. hh·p + p of each class,
    // which are not contiguous, so it returns them and they are placed afterwards.
    let bands: Vec<(usize, usize, Vec<f32>)> = (0..batch * h)
        .into_par_iter()
        .map(|bh| {
            let (b, hh) = (bh / h, bh % h);
            let xs = &x[(b * h + hh) * w * c..][..w * c];
            (b, hh, band(xs, hw, &folded))
        })
        .collect();
    for (b, hh, band) in bands {
        for cls in 0..k {
            for py in 0..p {
                let dst = ((b * k + cls) * rows + hh * p + py) * cols;
                out[dst..dst + cols].copy_from_slice(&band[(cls * p + py) * cols..][..cols]);
            }
        }
    }
    out
}

/// The LayerNorm's affine part folded into the class head: with n = (y − μ)/σ,
/// `(n ⊙ γ + β)·H + b = ((y − μ)·H')/σ + b'`, H' = diag(γ)·H (stored class-major),
/// b' = b + β·H. Each sub-pixel then costs one dot product per class.
struct Folded {
    /// H' transposed, `[classes, C]`.
    head_t: Vec<f32>,
    /// b', `[classes]`.
    bias: Vec<f32>,
}

impl Folded {
    fn new(hw: &HeadWeights<'_>) -> Self {
        let (c, k) = (hw.channels, hw.classes);
        let mut head_t = vec![0.0; k * c];
        let mut bias = hw.bias.to_vec();
        for d in 0..c {
            for cls in 0..k {
                let hv = hw.head[d * k + cls];
                head_t[cls * c + d] = hw.gamma[d] * hv;
                bias[cls] += hw.beta[d] * hv;
            }
        }
        Self { head_t, bias }
    }
}

/// The logits of one stride-4 row of cells, `[classes, p, W·p]`.
fn band(xs: &[f32], hw: &HeadWeights<'_>, f: &Folded) -> Vec<f32> {
    #[cfg(target_arch = "x86_64")]
    if super::scan::has_avx2() {
        // SAFETY: the CPU has AVX2 and FMA.
        return unsafe { band_avx2(xs, hw, f) };
    }
    band_body(xs, hw, f)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn band_avx2(xs: &[f32], hw: &HeadWeights<'_>, f: &Folded) -> Vec<f32> {
    band_body(xs, hw, f)
}

/// Partial sums in eight lanes: a single running sum is a strict-order reduction that the
/// compiler leaves scalar.
#[inline(always)]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let full = a.len() / 8 * 8;
    for (ca, cb) in a[..full].chunks_exact(8).zip(b[..full].chunks_exact(8)) {
        for l in 0..8 {
            acc[l] += ca[l] * cb[l];
        }
    }
    let tail: f32 = a[full..].iter().zip(&b[full..]).map(|(x, y)| x * y).sum();
    acc.iter().sum::<f32>() + tail
}

#[inline(always)]
fn band_body(xs: &[f32], hw: &HeadWeights<'_>, f: &Folded) -> Vec<f32> {
    let (c, p, k) = (hw.channels, hw.factor, hw.classes);
    let w = xs.len() / c.max(1);
    let cols = w * p;
    let mut out = vec![0.0f32; k * p * cols];
    let mut y = vec![0.0f32; p * p * c];
    let mut centred = vec![0.0f32; c];
    for (ww, x) in xs.chunks_exact(c).enumerate() {
        // y = x · E: rows of E are contiguous, so each input channel is one pass of
        // multiply-adds over all p²·C outputs.
        y.fill(0.0);
        for (&xi, row) in x.iter().zip(hw.expand.chunks_exact(p * p * c)) {
            for (yo, &eo) in y.iter_mut().zip(row) {
                *yo += xi * eo;
            }
        }
        for (sp, ys) in y.chunks_exact(c).enumerate() {
            let mean = ys.iter().sum::<f32>() / c as f32;
            for (d, v) in centred.iter_mut().zip(ys) {
                *d = v - mean;
            }
            // Biased variance, as Burn's LayerNorm.
            let var = dot(&centred, &centred) / c as f32;
            let inv = 1.0 / (var + hw.epsilon).sqrt();
            let (py, px) = (sp / p, sp % p);
            for cls in 0..k {
                let z = dot(&centred, &f.head_t[cls * c..(cls + 1) * c]);
                out[(cls * p + py) * cols + ww * p + px] = f.bias[cls] + inv * z;
            }
        }
    }
    out
}
