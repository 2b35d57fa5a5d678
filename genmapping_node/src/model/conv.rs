//! Direct 2-D convolutions and 2×2 max pooling on host buffers, each with its per-channel
//! epilogue (bias, ReLU, an inference BatchNorm, a residual) fused, for inference through the
//! OSM prior branch, the ERFNet encoder and the patch embedding. Their convolutions have few
//! channels (1 to 192) on small maps, where Burn's convolution and the separate passes of
//! bias, norm and activation cost more than the arithmetic (each branch alone at `lite`
//! sizes on a 2-core machine, Burn ops against these: the prior 14.1 against 8.0 ms, the
//! encoder over six cameras 19.6 against 7.8 ms).
//! Training keeps the Burn ops, which autodiff differentiates; tests hold the two equal.

use burn::nn::conv::Conv2d;
use burn::nn::{BatchNorm, PaddingConfig2d};
use burn::tensor::{Device, Tensor, TensorData};
use rayon::prelude::*;

use super::ModelError;

/// A batch of feature maps laid out `[N, H, C, W]`: every (image, row, channel) is one
/// contiguous row of W values, so one output row of a convolution, over all its channels, is
/// one contiguous block and a channel concatenation is a block per row.
#[derive(Debug, Clone, PartialEq)]
pub struct RowMaps {
    /// The values, `[N, H, C, W]`.
    pub data: Vec<f32>,
    /// Images.
    pub n: usize,
    /// Channels.
    pub c: usize,
    /// Rows.
    pub h: usize,
    /// Columns.
    pub w: usize,
}

impl RowMaps {
    /// Maps of zeros.
    pub fn zeros(n: usize, c: usize, h: usize, w: usize) -> Self {
        Self {
            data: vec![0.0; n * c * h * w],
            n,
            c,
            h,
            w,
        }
    }

    /// The maps of an `[N, C, H, W]` buffer.
    ///
    /// # Panics
    /// If the buffer does not hold N·C·H·W values.
    pub fn from_nchw(x: &[f32], [n, c, h, w]: [usize; 4]) -> Self {
        assert_eq!(x.len(), n * c * h * w, "RowMaps::from_nchw: buffer size");
        let mut out = Self::zeros(n, c, h, w);
        if out.data.is_empty() {
            return out;
        }
        for (i, block) in out.data.chunks_exact_mut(c * w).enumerate() {
            let (b, y) = (i / h, i % h);
            for (ch, dst) in block.chunks_exact_mut(w).enumerate() {
                dst.copy_from_slice(&x[((b * c + ch) * h + y) * w..][..w]);
            }
        }
        out
    }

    /// The maps as an `[N, C, H, W]` buffer.
    pub fn to_nchw(&self) -> Vec<f32> {
        let (c, h, w) = (self.c, self.h, self.w);
        let mut out = vec![0.0; self.data.len()];
        if out.is_empty() {
            return out;
        }
        for (i, block) in self.data.chunks_exact(c * w).enumerate() {
            let (b, y) = (i / h, i % h);
            for (ch, src) in block.chunks_exact(w).enumerate() {
                out[((b * c + ch) * h + y) * w..][..w].copy_from_slice(src);
            }
        }
        out
    }

    /// The maps as an `[N, H, W, C]` (channels-last) buffer.
    pub fn to_nhwc(&self) -> Vec<f32> {
        let (c, w) = (self.c, self.w);
        let mut out = vec![0.0; self.data.len()];
        if out.is_empty() {
            return out;
        }
        for (src, dst) in self
            .data
            .chunks_exact(c * w)
            .zip(out.chunks_exact_mut(c * w))
        {
            for (ch, row) in src.chunks_exact(w).enumerate() {
                for (x, &v) in row.iter().enumerate() {
                    dst[x * c + ch] = v;
                }
            }
        }
        out
    }

    /// Row y of channel `ch` of image b.
    fn row(&self, b: usize, y: usize, ch: usize) -> &[f32] {
        &self.data[((b * self.h + y) * self.c + ch) * self.w..][..self.w]
    }
}

/// Geometry of a convolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvShape {
    /// Kernel rows and columns.
    pub kernel: [usize; 2],
    /// Stride in rows and columns.
    pub stride: [usize; 2],
    /// Zero padding: top, left, bottom, right (Burn's `PaddingConfig2d::Explicit` order).
    pub padding: [usize; 4],
    /// Dilation in rows and columns.
    pub dilation: [usize; 2],
}

impl ConvShape {
    /// Output rows and columns for an `h × w` input, `None` where the kernel does not fit or
    /// a stride is zero.
    pub fn output(&self, h: usize, w: usize) -> Option<(usize, usize)> {
        let [pt, pl, pb, pr] = self.padding;
        let one = |n: usize, p: usize, k: usize, d: usize, s: usize| {
            let span = d.checked_mul(k.checked_sub(1)?)? + 1;
            let n = (n + p).checked_sub(span)?;
            (s > 0).then(|| n / s + 1)
        };
        Some((
            one(h, pt + pb, self.kernel[0], self.dilation[0], self.stride[0])?,
            one(w, pl + pr, self.kernel[1], self.dilation[1], self.stride[1])?,
        ))
    }
}

/// A convolution's weights `[C_out, C_in, kh, kw]` (Burn's layout), bias and geometry.
#[derive(Debug, Clone, Copy)]
pub struct ConvWeights<'a> {
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
    /// Weights, `[C_out, C_in, kh, kw]`.
    pub weight: &'a [f32],
    /// Bias, `[C_out]`.
    pub bias: Option<&'a [f32]>,
    /// Kernel, stride, padding, dilation.
    pub shape: ConvShape,
}

/// A per-channel affine map `y·scale + shift`: a BatchNorm at inference.
#[derive(Debug, Clone, PartialEq)]
pub struct Affine {
    /// Per-channel factor.
    pub scale: Vec<f32>,
    /// Per-channel offset.
    pub shift: Vec<f32>,
}

impl Affine {
    /// The inference BatchNorm `(y − mean)/√(var + ε)·γ + β` as an affine map.
    pub fn batch_norm(gamma: &[f32], beta: &[f32], mean: &[f32], var: &[f32], eps: f64) -> Self {
        let scale: Vec<f32> = gamma
            .iter()
            .zip(var)
            .map(|(&g, &v)| (f64::from(g) / (f64::from(v) + eps).sqrt()) as f32)
            .collect();
        let shift = beta
            .iter()
            .zip(mean)
            .zip(&scale)
            .map(|((&b, &m), &s)| b - m * s)
            .collect();
        Self { scale, shift }
    }

    /// The map for channels `from..from + len`.
    pub fn slice(&self, from: usize, len: usize) -> Affine {
        Affine {
            scale: self.scale[from..from + len].to_vec(),
            shift: self.shift[from..from + len].to_vec(),
        }
    }
}

/// What follows a convolution (or pool) per output channel, in this order: its bias, ReLU if
/// `relu_first`, the affine map, the residual, ReLU if `relu`.
#[derive(Debug, Clone, Copy, Default)]
pub struct Epilogue<'a> {
    /// ReLU before the affine map (a BatchNorm after the activation).
    pub relu_first: bool,
    /// Inference BatchNorm.
    pub affine: Option<&'a Affine>,
    /// Maps of the output's shape added before the last ReLU.
    pub residual: Option<&'a RowMaps>,
    /// ReLU at the end.
    pub relu: bool,
}

/// The convolution of `x` into new maps of `C_out` channels.
///
/// # Panics
/// If the buffers do not fit their sizes or the kernel does not fit the input: the callers
/// read all of them from one network.
pub fn conv2d(x: &RowMaps, cw: &ConvWeights<'_>, epi: &Epilogue<'_>) -> RowMaps {
    let (ho, wo) = output_size(x, cw);
    let mut out = RowMaps::zeros(x.n, cw.cout, ho, wo);
    conv2d_into(x, cw, epi, &mut out, 0);
    out
}

fn output_size(x: &RowMaps, cw: &ConvWeights<'_>) -> (usize, usize) {
    match cw.shape.output(x.h, x.w) {
        Some(s) => s,
        None => panic!(
            "conv2d: kernel {:?} does not fit a {}×{} input",
            cw.shape, x.h, x.w
        ),
    }
}

/// The convolution of `x` into channels `offset..offset + C_out` of `out`, which has the
/// output's images, rows and columns (a channel concatenation).
///
/// # Panics
/// As [`conv2d`], and if `out` does not have the output's size.
pub fn conv2d_into(
    x: &RowMaps,
    cw: &ConvWeights<'_>,
    epi: &Epilogue<'_>,
    out: &mut RowMaps,
    offset: usize,
) {
    let (ho, wo) = output_size(x, cw);
    let (cin, cout) = (cw.cin, cw.cout);
    let [kh, kw] = cw.shape.kernel;
    assert!(
        x.c == cin
            && cw.weight.len() == cout * cin * kh * kw
            && cw.bias.is_none_or(|b| b.len() == cout)
            && (out.n, out.h, out.w) == (x.n, ho, wo)
            && offset + cout <= out.c,
        "conv2d: buffers do not fit {cin} → {cout}, kernel {kh}×{kw}, output {}×{ho}×{wo}",
        x.n
    );
    check_epilogue(epi, cout, x.n, ho, wo);
    if out.data.is_empty() {
        return;
    }
    let zeros = vec![0.0f32; cout];
    let bias = cw.bias.unwrap_or(&zeros);
    let oc = out.c;
    let rows = x.n * ho;
    if cout >= CH_BLOCK && wo < PIXELS_BELOW_WIDTH {
        let plan = PixelPlan::new(cw, wo);
        out.data.par_chunks_mut(oc * wo).enumerate().for_each_init(
            || vec![0.0f32; plan.patch_len()],
            |patch, (i, block)| {
                let (b, oy) = (i / ho, i % ho);
                let dst = &mut block[offset * wo..(offset + cout) * wo];
                plan.build_patch(x, b, oy, patch);
                let patch = &*patch;
                // Few rows (the deep, small maps): the channel blocks are the parallelism.
                if rows < 4 * rayon::current_num_threads() {
                    dst.par_chunks_mut(CH_BLOCK * wo)
                        .enumerate()
                        .for_each(|(cb, d)| plan.channels(patch, cb, d));
                } else {
                    for (cb, d) in dst.chunks_mut(CH_BLOCK * wo).enumerate() {
                        plan.channels(patch, cb, d);
                    }
                }
                finish(dst, wo, bias, epi, b, oy);
            },
        );
        return;
    }
    let plan = RowPlan::new(x, cw);
    out.data.par_chunks_mut(oc * wo).enumerate().for_each_init(
        || vec![0.0f32; wo],
        |tmp, (i, block)| {
            let (b, oy) = (i / ho, i % ho);
            let dst = &mut block[offset * wo..(offset + cout) * wo];
            plan.row(b, oy, dst, tmp);
            finish(dst, wo, bias, epi, b, oy);
        },
    );
}

/// Output channels per block of the pixel kernel (two AVX2 registers).
const CH_BLOCK: usize = 16;
/// Output columns per block of the pixel kernel.
const PX_BLOCK: usize = 4;
/// Maps narrower than this, with at least [`CH_BLOCK`] output channels, take the pixel
/// kernel: the row kernel's vectors over so few columns are mostly tails.
const PIXELS_BELOW_WIDTH: usize = 64;

/// The pixel kernel of one convolution: per output row, the input patch of every output
/// column (one row of im2col), then blocks of [`PX_BLOCK`] columns × [`CH_BLOCK`] channels
/// accumulated in registers over all taps, vectorised over the channels.
struct PixelPlan<'a> {
    cw: &'a ConvWeights<'a>,
    /// Weights `[K][C_pad]`, K = C_in·kh·kw taps, C_out padded with zeros to whole blocks.
    taps: Vec<f32>,
    /// Padded output channels.
    cpad: usize,
    /// Output columns.
    wo: usize,
}

impl<'a> PixelPlan<'a> {
    fn new(cw: &'a ConvWeights<'a>, wo: usize) -> Self {
        let cpad = cw.cout.next_multiple_of(CH_BLOCK);
        Self {
            cw,
            taps: tap_major(cw, cpad),
            cpad,
            wo,
        }
    }

    fn taps_len(&self) -> usize {
        self.taps.len() / self.cpad
    }

    /// `[W_out / PX_BLOCK][K][PX_BLOCK]`, W_out rounded up.
    fn patch_len(&self) -> usize {
        self.wo.next_multiple_of(PX_BLOCK) * self.taps_len()
    }

    /// The patch of output row `oy` of image b, zeros in the padding.
    fn build_patch(&self, x: &RowMaps, b: usize, oy: usize, patch: &mut [f32]) {
        let s = &self.cw.shape;
        let ([kh, kw], [sy, sx], [dy, dx]) = (s.kernel, s.stride, s.dilation);
        let (pt, pl) = (s.padding[0], s.padding[1]);
        let k = self.taps_len();
        // Block by block of PX_BLOCK columns, tap by tap: the writes are sequential and every
        // value is written (zeros in the padding and past the last column).
        for (pb, dst) in patch.chunks_exact_mut(k * PX_BLOCK).enumerate() {
            let mut taps = dst.as_chunks_mut::<PX_BLOCK>().0.iter_mut();
            for ci in 0..self.cw.cin {
                for ky in 0..kh {
                    let row = (oy * sy + ky * dy)
                        .checked_sub(pt)
                        .filter(|&y| y < x.h)
                        .map(|iy| x.row(b, iy, ci));
                    for kx in 0..kw {
                        let Some(lanes) = taps.next() else { return };
                        for (j, v) in lanes.iter_mut().enumerate() {
                            let o = pb * PX_BLOCK + j;
                            let ix = (o * sx + kx * dx).checked_sub(pl);
                            *v = match (row, ix) {
                                (Some(r), Some(ix)) if o < self.wo && ix < r.len() => r[ix],
                                _ => 0.0,
                            };
                        }
                    }
                }
            }
        }
    }

    /// Channel block `cb` of the output row into `dst` (`[≤ CH_BLOCK][W_out]`).
    fn channels(&self, patch: &[f32], cb: usize, dst: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if super::scan::has_avx2() {
            // SAFETY: the CPU has AVX2 and FMA.
            unsafe { self.channels_avx2(patch, cb, dst) };
            return;
        }
        self.channels_body(patch, cb, dst);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn channels_avx2(&self, patch: &[f32], cb: usize, dst: &mut [f32]) {
        self.channels_body(patch, cb, dst);
    }

    #[inline(always)]
    fn channels_body(&self, patch: &[f32], cb: usize, dst: &mut [f32]) {
        let (k, wo, cpad) = (self.taps_len(), self.wo, self.cpad);
        let valid = (self.cw.cout - cb * CH_BLOCK).min(CH_BLOCK);
        for (pb, pp) in patch.chunks_exact(k * PX_BLOCK).enumerate() {
            let mut acc = [[0.0f32; CH_BLOCK]; PX_BLOCK];
            for (t, p) in pp.chunks_exact(PX_BLOCK).enumerate() {
                let w = &self.taps[t * cpad + cb * CH_BLOCK..][..CH_BLOCK];
                for (a, &pv) in acc.iter_mut().zip(p) {
                    for (a, &wv) in a.iter_mut().zip(w) {
                        *a += pv * wv;
                    }
                }
            }
            for (j, a) in acc.iter().enumerate() {
                let o = pb * PX_BLOCK + j;
                if o < wo {
                    for (c, &v) in a[..valid].iter().enumerate() {
                        dst[c * wo + o] = v;
                    }
                }
            }
        }
    }
}

fn check_epilogue(epi: &Epilogue<'_>, c: usize, n: usize, h: usize, w: usize) {
    assert!(
        epi.affine
            .is_none_or(|a| a.scale.len() == c && a.shift.len() == c)
            && epi
                .residual
                .is_none_or(|r| (r.n, r.c, r.h, r.w) == (n, c, h, w)),
        "conv2d: epilogue does not fit {c} channels of {n}×{h}×{w}"
    );
}

/// The weights `[K][width]`, K = C_in·kh·kw taps: for each tap the C_out weights it
/// multiplies, then zeros up to `width` (≥ C_out).
fn tap_major(cw: &ConvWeights<'_>, width: usize) -> Vec<f32> {
    let k = cw.cin * cw.shape.kernel[0] * cw.shape.kernel[1];
    let mut taps = vec![0.0f32; k * width];
    for co in 0..cw.cout {
        for t in 0..k {
            taps[t * width + co] = cw.weight[co * k + t];
        }
    }
    taps
}

/// The row kernel of one convolution: each output row of every output channel accumulated
/// from gathered input rows, vectorised over the columns, four channels per pass.
struct RowPlan<'a> {
    x: &'a RowMaps,
    cw: &'a ConvWeights<'a>,
    /// Tap-major weights: for each (ci, ky, kx) the C_out weights one input row multiplies.
    taps: Vec<f32>,
}

impl<'a> RowPlan<'a> {
    fn new(x: &'a RowMaps, cw: &'a ConvWeights<'a>) -> Self {
        Self {
            x,
            cw,
            taps: tap_major(cw, cw.cout),
        }
    }

    /// Output row `oy` of image b, every channel, into `dst` (`[C_out, W_out]`).
    fn row(&self, b: usize, oy: usize, dst: &mut [f32], tmp: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if super::scan::has_avx2() {
            // SAFETY: the CPU has AVX2 and FMA.
            unsafe { self.row_avx2(b, oy, dst, tmp) };
            return;
        }
        self.row_body(b, oy, dst, tmp);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn row_avx2(&self, b: usize, oy: usize, dst: &mut [f32], tmp: &mut [f32]) {
        self.row_body(b, oy, dst, tmp);
    }

    #[inline(always)]
    fn row_body(&self, b: usize, oy: usize, dst: &mut [f32], tmp: &mut [f32]) {
        let (x, cw, taps) = (self.x, self.cw, &self.taps);
        let s = &cw.shape;
        let ([kh, kw], [sy, sx], [dy, dx]) = (s.kernel, s.stride, s.dilation);
        let (pt, pl) = (s.padding[0], s.padding[1]);
        let (cout, wo) = (cw.cout, tmp.len());
        dst.fill(0.0);
        for ci in 0..cw.cin {
            for ky in 0..kh {
                // Rows in the padding contribute nothing.
                let Some(iy) = (oy * sy + ky * dy).checked_sub(pt).filter(|&y| y < x.h) else {
                    continue;
                };
                let row = x.row(b, iy, ci);
                for kx in 0..kw {
                    gather(row, sx, (kx * dx) as isize - pl as isize, tmp);
                    let ws = &taps[((ci * kh + ky) * kw + kx) * cout..][..cout];
                    // Four output channels per pass over the gathered row: a quarter of the loads.
                    let mut quads = dst.chunks_exact_mut(4 * wo);
                    let mut wq = ws.chunks_exact(4);
                    for (d, w) in (&mut quads).zip(&mut wq) {
                        let (d0, rest) = d.split_at_mut(wo);
                        let (d1, rest) = rest.split_at_mut(wo);
                        let (d2, d3) = rest.split_at_mut(wo);
                        let (w0, w1, w2, w3) = (w[0], w[1], w[2], w[3]);
                        for i in 0..wo {
                            let t = tmp[i];
                            d0[i] += w0 * t;
                            d1[i] += w1 * t;
                            d2[i] += w2 * t;
                            d3[i] += w3 * t;
                        }
                    }
                    for (d, &w) in quads
                        .into_remainder()
                        .chunks_exact_mut(wo)
                        .zip(wq.remainder())
                    {
                        for (d, &t) in d.iter_mut().zip(tmp.iter()) {
                            *d += w * t;
                        }
                    }
                }
            }
        }
    }
}

/// `tmp[o] = row[o·stride + offset]`, zero where that falls outside the row (the padding).
#[inline(always)]
fn gather(row: &[f32], stride: usize, offset: isize, tmp: &mut [f32]) {
    let w = row.len() as isize;
    let st = stride as isize;
    // Outputs o with 0 ≤ o·st + offset < w: o from ceil(−offset/st) to ceil((w − offset)/st).
    let lo = if offset >= 0 {
        0
    } else {
        ((-offset + st - 1) / st) as usize
    };
    let hi = (((w - offset).max(0) + st - 1) / st) as usize;
    let (lo, hi) = (lo.min(tmp.len()), hi.min(tmp.len()));
    if lo >= hi {
        // A tap that lies in the padding for every output (a dilation wider than the row).
        tmp.fill(0.0);
        return;
    }
    tmp[..lo].fill(0.0);
    tmp[hi..].fill(0.0);
    if stride == 1 {
        let start = (lo as isize + offset) as usize;
        tmp[lo..hi].copy_from_slice(&row[start..start + (hi - lo)]);
    } else {
        for (o, t) in tmp[lo..hi].iter_mut().enumerate() {
            *t = row[((lo + o) as isize * st + offset) as usize];
        }
    }
}

/// The epilogue over one output row `dst` (`[C, W]`) of image b, row y.
fn finish(dst: &mut [f32], w: usize, bias: &[f32], epi: &Epilogue<'_>, b: usize, y: usize) {
    for (ch, row) in dst.chunks_exact_mut(w).enumerate() {
        let bv = bias[ch];
        let (scale, shift) = epi
            .affine
            .map_or((1.0, 0.0), |a| (a.scale[ch], a.shift[ch]));
        let res = epi.residual.map(|r| r.row(b, y, ch));
        for (i, v) in row.iter_mut().enumerate() {
            let mut z = *v + bv;
            if epi.relu_first {
                z = z.max(0.0);
            }
            z = z * scale + shift;
            if let Some(r) = res {
                z += r[i];
            }
            if epi.relu {
                z = z.max(0.0);
            }
            *v = z;
        }
    }
}

/// 2×2 max pooling with stride 2 of `x` into channels `offset..offset + C` of `out`, which
/// has half its rows and columns, followed by the epilogue (no bias).
///
/// # Panics
/// If `out` does not have the pooled size or too few channels.
pub fn max_pool2_into(x: &RowMaps, epi: &Epilogue<'_>, out: &mut RowMaps, offset: usize) {
    let (ho, wo) = (x.h / 2, x.w / 2);
    assert!(
        (out.n, out.h, out.w) == (x.n, ho, wo) && offset + x.c <= out.c,
        "max_pool2: output {}×{}×{} does not fit {}×{}×{} pooled",
        out.n,
        out.h,
        out.w,
        x.n,
        x.h,
        x.w
    );
    check_epilogue(epi, x.c, x.n, ho, wo);
    if out.data.is_empty() {
        return;
    }
    let zeros = vec![0.0f32; x.c];
    let oc = out.c;
    out.data
        .par_chunks_mut(oc * wo)
        .enumerate()
        .for_each(|(i, block)| {
            let (b, oy) = (i / ho, i % ho);
            let dst = &mut block[offset * wo..(offset + x.c) * wo];
            for (ch, d) in dst.chunks_exact_mut(wo).enumerate() {
                let (r0, r1) = (x.row(b, 2 * oy, ch), x.row(b, 2 * oy + 1, ch));
                for (o, d) in d.iter_mut().enumerate() {
                    *d = r0[2 * o]
                        .max(r0[2 * o + 1])
                        .max(r1[2 * o].max(r1[2 * o + 1]));
                }
            }
            finish(dst, wo, &zeros, epi, b, oy);
        });
}

/// A Burn [`Conv2d`]'s weights and geometry, read back to the host.
#[derive(Debug, Clone)]
pub struct HostConv {
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
    /// Weights, `[C_out, C_in, kh, kw]`.
    pub weight: Vec<f32>,
    /// Bias, `[C_out]`.
    pub bias: Option<Vec<f32>>,
    /// Kernel, stride, padding, dilation.
    pub shape: ConvShape,
}

impl HostConv {
    /// Reads `conv` (named `name` in errors) back from its device.
    ///
    /// # Errors
    /// A grouped convolution, `Same` padding or a failed read-back.
    pub fn read(conv: &Conv2d, name: &str) -> Result<Self, ModelError> {
        if conv.groups != 1 {
            return Err(ModelError::Input(format!(
                "{name}: host convolution needs groups = 1, not {}",
                conv.groups
            )));
        }
        let padding = match conv.padding {
            PaddingConfig2d::Explicit(t, l, b, r) => [t, l, b, r],
            PaddingConfig2d::Valid => [0; 4],
            PaddingConfig2d::Same => {
                return Err(ModelError::Input(format!(
                    "{name}: host convolution needs explicit padding"
                )));
            }
        };
        let [cout, cin, _, _] = conv.weight.dims();
        let weight = read_vec(conv.weight.val(), name)?;
        let bias = match &conv.bias {
            Some(b) => Some(read_vec(b.val(), name)?),
            None => None,
        };
        Ok(Self {
            cin,
            cout,
            weight,
            bias,
            shape: ConvShape {
                kernel: conv.kernel_size,
                stride: conv.stride,
                padding,
                dilation: conv.dilation,
            },
        })
    }

    /// Pads an `input` of rows × columns with zeros below and to the right up to `padded`, as
    /// part of this convolution's own padding (no padded copy of the input).
    ///
    /// # Errors
    /// An input larger than `padded` (`name` says which).
    pub fn pad_input_to(
        &mut self,
        input: [usize; 2],
        padded: [usize; 2],
        name: &str,
    ) -> Result<(), ModelError> {
        let (Some(rows), Some(cols)) = (
            padded[0].checked_sub(input[0]),
            padded[1].checked_sub(input[1]),
        ) else {
            return Err(ModelError::Input(format!(
                "{name} {}×{} is larger than its padded size {padded:?}",
                input[0], input[1]
            )));
        };
        self.shape.padding[2] += rows;
        self.shape.padding[3] += cols;
        Ok(())
    }

    /// The weights as [`conv2d`] takes them.
    pub fn weights(&self) -> ConvWeights<'_> {
        ConvWeights {
            cin: self.cin,
            cout: self.cout,
            weight: &self.weight,
            bias: self.bias.as_deref(),
            shape: self.shape,
        }
    }
}

/// A Burn [`BatchNorm`] at inference (its running statistics) as an affine map.
///
/// # Errors
/// A failed read-back.
pub fn read_batch_norm(bn: &BatchNorm, name: &str) -> Result<Affine, ModelError> {
    Ok(Affine::batch_norm(
        &read_vec(bn.gamma.val(), name)?,
        &read_vec(bn.beta.val(), name)?,
        &read_vec(bn.running_mean.value(), name)?,
        &read_vec(bn.running_var.value(), name)?,
        bn.epsilon,
    ))
}

/// An `[N, C, H, W]` tensor as host maps.
///
/// # Errors
/// A failed read-back.
pub fn read_maps(t: Tensor<4>, name: &str) -> Result<RowMaps, ModelError> {
    let dims = t.dims();
    Ok(RowMaps::from_nchw(&read_vec(t, name)?, dims))
}

/// Host maps as an `[N, C, H, W]` tensor on `device`.
pub fn maps_tensor(m: &RowMaps, device: &Device) -> Tensor<4> {
    Tensor::from_data(TensorData::new(m.to_nchw(), [m.n, m.c, m.h, m.w]), device)
}

/// A tensor's values read back to the host (`name` says which in the error).
///
/// # Errors
/// A failed read-back.
pub fn read_vec<const D: usize>(t: Tensor<D>, name: &str) -> Result<Vec<f32>, ModelError> {
    t.into_data()
        .try_into_vec::<f32>()
        .map_err(|e| ModelError::Readback(format!("{name}: {e:?}")))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random(len: usize, rng: &mut ChaCha8Rng) -> Vec<f32> {
        (0..len).map(|_| rng.random_range(-1.0f32..1.0)).collect()
    }

    /// The convolution by its definition over an `[N, C, H, W]` buffer, in f64.
    fn naive(x: &[f32], [n, c, h, w]: [usize; 4], cw: &ConvWeights<'_>) -> Vec<f64> {
        let (ho, wo) = cw.shape.output(h, w).unwrap();
        let [kh, kw] = cw.shape.kernel;
        let s = cw.shape;
        let mut out = vec![0.0f64; n * cw.cout * ho * wo];
        for b in 0..n {
            for co in 0..cw.cout {
                for oy in 0..ho {
                    for ox in 0..wo {
                        let mut acc = cw.bias.map_or(0.0, |b| f64::from(b[co]));
                        for ci in 0..c {
                            for ky in 0..kh {
                                for kx in 0..kw {
                                    let iy = (oy * s.stride[0] + ky * s.dilation[0]) as isize
                                        - s.padding[0] as isize;
                                    let ix = (ox * s.stride[1] + kx * s.dilation[1]) as isize
                                        - s.padding[1] as isize;
                                    if iy < 0 || ix < 0 || iy >= h as isize || ix >= w as isize {
                                        continue;
                                    }
                                    let xv = x[((b * c + ci) * h + iy as usize) * w + ix as usize];
                                    let wv = cw.weight[((co * c + ci) * kh + ky) * kw + kx];
                                    acc += f64::from(xv) * f64::from(wv);
                                }
                            }
                        }
                        out[((b * cw.cout + co) * ho + oy) * wo + ox] = acc;
                    }
                }
            }
        }
        out
    }

    #[test]
    fn layouts_round_trip() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let x = random(2 * 3 * 4 * 5, &mut rng);
        let m = RowMaps::from_nchw(&x, [2, 3, 4, 5]);
        assert_eq!(m.to_nchw(), x);
        // Image 1, row 2, channel 0 is NCHW offset ((1·3 + 0)·4 + 2)·5.
        assert_eq!(m.row(1, 2, 0), &x[70..75]);
        let nhwc = m.to_nhwc();
        // (b 1, y 2, x 3, c 1): NHWC ((1·4 + 2)·5 + 3)·3 + 1, NCHW ((1·3 + 1)·4 + 2)·5 + 3.
        assert_eq!(nhwc[100], x[93]);
    }

    #[test]
    fn convolutions_match_their_definition() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        // (cin, cout, kernel, stride, padding, dilation, h, w): the shapes the network uses
        // (4/2/1, 3/1/1, 3×1 and 1×3 dilated, 3×3/2, 4×4/4 with bottom-right padding) with
        // channel counts that leave a remainder after the blocks of four.
        let cases = [
            (1, 8, [4, 4], [2, 2], [1, 1, 1, 1], [1, 1], 10, 14),
            (5, 7, [3, 3], [1, 1], [1, 1, 1, 1], [1, 1], 6, 9),
            (6, 6, [3, 1], [1, 1], [2, 0, 2, 0], [2, 1], 9, 7),
            (6, 5, [1, 3], [1, 1], [0, 4, 0, 4], [1, 4], 5, 11),
            (3, 5, [3, 3], [2, 2], [1, 1, 1, 1], [1, 1], 8, 12),
            (3, 6, [4, 4], [4, 4], [0, 0, 3, 1], [1, 1], 9, 15),
            // At least 16 output channels on narrow maps: the pixel kernel, with channel
            // and column counts that are not whole blocks.
            (7, 20, [4, 4], [2, 2], [1, 1, 1, 1], [1, 1], 9, 14),
            (9, 32, [3, 3], [1, 1], [1, 1, 1, 1], [1, 1], 3, 5),
            (5, 16, [3, 1], [1, 1], [2, 0, 2, 0], [2, 1], 6, 7),
            // Dilations wider than the map: some taps see only padding.
            (4, 4, [1, 3], [1, 1], [0, 4, 0, 4], [1, 4], 3, 2),
            (4, 4, [3, 1], [1, 1], [4, 0, 4, 0], [4, 1], 2, 3),
        ];
        for (cin, cout, kernel, stride, padding, dilation, h, w) in cases {
            let n = 2;
            let x = random(n * cin * h * w, &mut rng);
            let weight = random(cout * cin * kernel[0] * kernel[1], &mut rng);
            let bias = random(cout, &mut rng);
            let shape = ConvShape {
                kernel,
                stride,
                padding,
                dilation,
            };
            let cw = ConvWeights {
                cin,
                cout,
                weight: &weight,
                bias: Some(&bias),
                shape,
            };
            let want = naive(&x, [n, cin, h, w], &cw);
            let got = conv2d(
                &RowMaps::from_nchw(&x, [n, cin, h, w]),
                &cw,
                &Epilogue::default(),
            );
            let (ho, wo) = shape.output(h, w).unwrap();
            assert_eq!((got.h, got.w, got.c), (ho, wo, cout), "{shape:?}");
            for (g, w) in got.to_nchw().iter().zip(&want) {
                assert!((f64::from(*g) - w).abs() < 1e-5, "{shape:?}: {g} vs {w}");
            }
        }
    }

    #[test]
    fn epilogue_and_pool_apply_in_order() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (n, c, h, w) = (1, 5, 4, 6);
        let x = RowMaps::from_nchw(&random(n * c * h * w, &mut rng), [n, c, h, w]);
        let weight = random(c * c * 9, &mut rng);
        let bias = random(c, &mut rng);
        let affine = Affine {
            scale: random(c, &mut rng),
            shift: random(c, &mut rng),
        };
        let residual = RowMaps::from_nchw(&random(n * c * h * w, &mut rng), [n, c, h, w]);
        let cw = ConvWeights {
            cin: c,
            cout: c,
            weight: &weight,
            bias: Some(&bias),
            shape: ConvShape {
                kernel: [3, 3],
                stride: [1, 1],
                padding: [1, 1, 1, 1],
                dilation: [1, 1],
            },
        };
        let plain = conv2d(&x, &cw, &Epilogue::default());
        for relu_first in [false, true] {
            let epi = Epilogue {
                relu_first,
                affine: Some(&affine),
                residual: Some(&residual),
                relu: true,
            };
            let got = conv2d(&x, &cw, &epi);
            for b in 0..n {
                for y in 0..h {
                    for ch in 0..c {
                        for i in 0..w {
                            let mut z = plain.row(b, y, ch)[i];
                            if relu_first {
                                z = z.max(0.0);
                            }
                            z = z * affine.scale[ch] + affine.shift[ch] + residual.row(b, y, ch)[i];
                            assert_eq!(got.row(b, y, ch)[i], z.max(0.0));
                        }
                    }
                }
            }
        }
        // Pooling into the channels after a 2-channel block.
        let mut out = RowMaps::zeros(n, c + 2, h / 2, w / 2);
        let pool_affine = affine.clone();
        let epi = Epilogue {
            affine: Some(&pool_affine),
            relu: true,
            ..Epilogue::default()
        };
        max_pool2_into(&x, &epi, &mut out, 2);
        for y in 0..h / 2 {
            for ch in 0..c {
                for o in 0..w / 2 {
                    let m = [(0, 0), (0, 1), (1, 0), (1, 1)]
                        .iter()
                        .map(|&(dy, dx)| x.row(0, 2 * y + dy, ch)[2 * o + dx])
                        .fold(f32::MIN, f32::max);
                    let z = (m * affine.scale[ch] + affine.shift[ch]).max(0.0);
                    assert_eq!(out.row(0, y, ch + 2)[o], z);
                    assert_eq!(out.row(0, y, ch % 2)[o], 0.0);
                }
            }
        }
    }

    /// Moves a BatchNorm's parameters and statistics away from their initial values, as in
    /// trained weights, so that tests of the host paths see every term of the norm.
    pub(crate) fn trained_like(bn: &mut BatchNorm) {
        let [c] = bn.gamma.dims();
        let device = bn.gamma.device();
        let r = |lo: f64, hi: f64| {
            Tensor::<1>::random([c], burn::tensor::Distribution::Uniform(lo, hi), &device)
        };
        bn.gamma = burn::module::Param::from_tensor(r(0.5, 1.5));
        bn.beta = burn::module::Param::from_tensor(r(-0.5, 0.5));
        bn.running_mean = burn::module::RunningState::new(r(-0.3, 0.3));
        bn.running_var = burn::module::RunningState::new(r(0.2, 2.0));
    }

    #[test]
    fn batch_norm_affine_is_the_inference_norm() {
        let a = Affine::batch_norm(&[2.0, 0.5], &[0.1, -0.3], &[1.0, -2.0], &[4.0, 0.25], 0.0);
        let y = [3.0f32, 1.0];
        let want = [(3.0 - 1.0) / 2.0 * 2.0 + 0.1, (1.0 + 2.0) / 0.5 * 0.5 - 0.3];
        for ch in 0..2 {
            assert!((y[ch] * a.scale[ch] + a.shift[ch] - want[ch]).abs() < 1e-6);
        }
    }
}
