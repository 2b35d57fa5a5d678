//! The selective scan (S6) of the Mamba blocks as its own kernel: plain Rust over raw buffers,
//! multi-threaded over scan groups, vectorised over the state dimension, with a hand-written
//! backward pass (the same recurrence run backwards in time).
//!
//! Per channel d (of group g = d / E) and time t: `h_t = exp(Δ_t A_d) ⊙ h_{t−1} + Δ_t B_t u_t`,
//! `y_t = C_tᵀ h_t + D_d u_t`, with `h_{−1} = 0`. One tensor op per time step would cost a dispatch
//! per step and a materialised `E·L·N` tensor per op (114–690 ms measured for a lite block,
//! docs/DESIGN.md, Facts for contributors); this runs the recurrence in registers.

use rayon::prelude::*;
use thiserror::Error;

/// Sizes of one selective scan call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ScanShape {
    /// Batch size B.
    pub batch: usize,
    /// Scan groups K (the four SS2D directions): B and C are shared by the channels of a group.
    pub groups: usize,
    /// Channels per group E.
    pub channels: usize,
    /// Sequence length L.
    pub len: usize,
    /// State size N.
    pub state: usize,
}

impl ScanShape {
    /// All channels, `K · E`.
    pub fn total_channels(&self) -> usize {
        self.groups * self.channels
    }
    /// Length of `u`, `delta` and `y`: `B · K · E · L`.
    pub fn seq_len(&self) -> usize {
        self.batch * self.total_channels() * self.len
    }
    /// Length of `b` and `c`: `B · K · L · N`.
    pub fn bc_len(&self) -> usize {
        self.batch * self.groups * self.len * self.state
    }
    /// Length of `a`: `K · E · N`.
    pub fn a_len(&self) -> usize {
        self.total_channels() * self.state
    }
}

/// Buffers that do not match the shape they are given with.
#[derive(Debug, Error, PartialEq, Eq)]
#[error("selective scan: {name} holds {got} values, shape {shape:?} needs {want}")]
pub struct ScanError {
    /// Which buffer.
    pub name: &'static str,
    /// Its length.
    pub got: usize,
    /// The length the shape needs.
    pub want: usize,
    /// The shape.
    pub shape: ScanShape,
}

/// The inputs of a selective scan, borrowed.
///
/// Layouts: `u`, `delta`: [B, K·E, L]; `a`: [K·E, N]; `b`, `c`: [B, K, L, N] (time-major, so
/// the N values of one step are contiguous); `d`: [K·E].
#[derive(Debug, Clone, Copy)]
pub struct ScanInputs<'a> {
    /// Sizes.
    pub shape: ScanShape,
    /// Input sequence u.
    pub u: &'a [f32],
    /// Step sizes Δ (already through softplus, > 0).
    pub delta: &'a [f32],
    /// State matrix A (negative: −exp(A_log)).
    pub a: &'a [f32],
    /// Input projection B_t.
    pub b: &'a [f32],
    /// Output projection C_t.
    pub c: &'a [f32],
    /// Skip D.
    pub d: &'a [f32],
}

/// Owned copies of the inputs of a selective scan, in the layouts of [`ScanInputs`].
#[derive(Debug, Clone, PartialEq)]
pub struct ScanBuffers {
    /// Sizes.
    pub shape: ScanShape,
    /// Input sequence u.
    pub u: Vec<f32>,
    /// Step sizes Δ.
    pub delta: Vec<f32>,
    /// State matrix A.
    pub a: Vec<f32>,
    /// Input projection B_t.
    pub b: Vec<f32>,
    /// Output projection C_t.
    pub c: Vec<f32>,
    /// Skip D.
    pub d: Vec<f32>,
}

impl ScanBuffers {
    /// The buffers borrowed as kernel inputs.
    pub fn view(&self) -> ScanInputs<'_> {
        ScanInputs {
            shape: self.shape,
            u: &self.u,
            delta: &self.delta,
            a: &self.a,
            b: &self.b,
            c: &self.c,
            d: &self.d,
        }
    }
}

/// Gradients of a selective scan with respect to every input, in the inputs' layouts.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanGrads {
    /// ∂loss/∂u.
    pub u: Vec<f32>,
    /// ∂loss/∂Δ.
    pub delta: Vec<f32>,
    /// ∂loss/∂A.
    pub a: Vec<f32>,
    /// ∂loss/∂B.
    pub b: Vec<f32>,
    /// ∂loss/∂C.
    pub c: Vec<f32>,
    /// ∂loss/∂D.
    pub d: Vec<f32>,
}

impl ScanInputs<'_> {
    fn check(&self) -> Result<(), ScanError> {
        let s = self.shape;
        let err = |name, got, want| {
            Err(ScanError {
                name,
                got,
                want,
                shape: s,
            })
        };
        for (name, got, want) in [
            ("u", self.u.len(), s.seq_len()),
            ("delta", self.delta.len(), s.seq_len()),
            ("a", self.a.len(), s.a_len()),
            ("b", self.b.len(), s.bc_len()),
            ("c", self.c.len(), s.bc_len()),
            ("d", self.d.len(), s.total_channels()),
        ] {
            if got != want {
                return err(name, got, want);
            }
        }
        Ok(())
    }
}

/// `exp(x)` for x ≤ 0 to ~2 ulp, in plain arithmetic so that loops over it vectorise
/// (`f32::exp` is a libm call per element).
#[inline(always)]
fn exp_neg(x: f32) -> f32 {
    // exp(x) = 2^k · exp(r), k = round(x / ln 2), r = x − k·ln 2 ∈ [−ln2/2, ln2/2] computed
    // with ln 2 split in two (Cody–Waite) so r keeps its bits even for |x| ≈ 80; exp(r) by its
    // degree-6 Taylor polynomial, whose remainder there is ~1e-7.
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    let x = x.max(-87.0);
    // Adding 1.5·2²³ rounds to the nearest integer and leaves it in the low mantissa bits, so
    // k needs no float→int conversion (which `as` makes saturating and scalar).
    const MAGIC: f32 = 12_582_912.0;
    let kk = x * std::f32::consts::LOG2_E + MAGIC;
    let k = kk - MAGIC;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0))))));
    let scale =
        f32::from_bits((kk.to_bits().wrapping_sub(MAGIC.to_bits()).wrapping_add(127)) << 23);
    p * scale
}

/// Width of the partial sums over the state: one AVX register of f32.
const LANES: usize = 8;

/// One channel's inputs: its sequences, its row of A, its group's B and C, its skip.
struct Channel<'a> {
    u: &'a [f32],
    delta: &'a [f32],
    a: &'a [f32],
    b: &'a [f32],
    c: &'a [f32],
    d: f32,
}

/// Runs the forward scan of one channel; writes y and, if `states` is given, every h_t
/// (time-major [L, N]) for the backward pass.
#[inline(always)]
// Indexing several slices by the same state index reads clearer than zipping five of them.
#[allow(clippy::needless_range_loop)]
fn channel_forward(ch: &Channel<'_>, y: &mut [f32], h: &mut [f32], mut states: Option<&mut [f32]>) {
    let n = h.len();
    let full = n / LANES * LANES;
    h.fill(0.0);
    for t in 0..y.len() {
        let (dt, ut) = (ch.delta[t], ch.u[t]);
        let bt = &ch.b[t * n..(t + 1) * n];
        let ct = &ch.c[t * n..(t + 1) * n];
        let dtu = dt * ut;
        // LANES partial sums: a single running sum is a strict-order reduction the compiler may
        // not vectorise, and it would keep the whole state loop scalar.
        let mut acc = [0.0f32; LANES];
        // Fixed-size chunks: no bounds checks inside, so each chunk is one vector operation.
        for (((hc, ac), bc), cc) in h[..full]
            .chunks_exact_mut(LANES)
            .zip(ch.a[..full].chunks_exact(LANES))
            .zip(bt[..full].chunks_exact(LANES))
            .zip(ct[..full].chunks_exact(LANES))
        {
            for l in 0..LANES {
                let hi = exp_neg(dt * ac[l]) * hc[l] + dtu * bc[l];
                hc[l] = hi;
                acc[l] += cc[l] * hi;
            }
        }
        for i in full..n {
            let hi = exp_neg(dt * ch.a[i]) * h[i] + dtu * bt[i];
            h[i] = hi;
            acc[0] += ct[i] * hi;
        }
        y[t] = acc.iter().sum::<f32>() + ch.d * ut;
        if let Some(s) = states.as_deref_mut() {
            s[t * n..(t + 1) * n].copy_from_slice(h);
        }
    }
}

/// The channel `j` of (batch, group) `bg`.
#[inline(always)]
fn channel<'a>(s: ScanShape, inp: &ScanInputs<'a>, bg: usize, j: usize) -> Channel<'a> {
    let (l, n, e) = (s.len, s.state, s.channels);
    let (batch, g) = (bg / s.groups, bg % s.groups);
    let ch = g * e + j;
    let seq = (batch * s.total_channels() + ch) * l;
    Channel {
        u: &inp.u[seq..seq + l],
        delta: &inp.delta[seq..seq + l],
        a: &inp.a[ch * n..(ch + 1) * n],
        b: &inp.b[bg * l * n..(bg + 1) * l * n],
        c: &inp.c[bg * l * n..(bg + 1) * l * n],
        d: inp.d[ch],
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2;
pub mod map;
pub mod silu;
pub mod softplus;

/// Whether the AVX2 + FMA kernels can run here (checked once per call; the check is cached).
pub(crate) fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The forward scan of one (batch, group) into its rows of y, channel by channel.
fn group_forward(s: ScanShape, inp: &ScanInputs<'_>, bg: usize, y: &mut [f32], fast: bool) {
    let l = s.len;
    let mut first = 0;
    #[cfg(target_arch = "x86_64")]
    if fast {
        let mut scratch = avx2::Scratch::default();
        while first + avx2::BLOCK <= s.channels {
            // SAFETY: `fast` is only set when the CPU has AVX2 and FMA.
            unsafe { avx2::block_forward(s, inp, bg, first, y, &mut scratch) };
            first += avx2::BLOCK;
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = fast;
    let mut h = vec![0.0f32; s.state];
    for j in first..s.channels {
        channel_forward(
            &channel(s, inp, bg, j),
            &mut y[j * l..(j + 1) * l],
            &mut h,
            None,
        );
    }
}

/// The forward scan: y of shape [B, K·E, L].
pub fn selective_scan(inp: &ScanInputs<'_>) -> Result<Vec<f32>, ScanError> {
    selective_scan_with(inp, has_avx2())
}

/// The forward scan, on the AVX2 kernel if `fast` (and the CPU has it) or the portable one.
pub(crate) fn selective_scan_with(inp: &ScanInputs<'_>, fast: bool) -> Result<Vec<f32>, ScanError> {
    inp.check()?;
    let fast = fast && has_avx2();
    let s = inp.shape;
    let mut y = vec![0.0f32; s.seq_len()];
    // One task per (batch, group): the channels of a group are contiguous in y.
    let per_group = s.channels * s.len;
    if per_group > 0 {
        y.par_chunks_mut(per_group)
            .enumerate()
            .for_each(|(bg, yg)| group_forward(s, inp, bg, yg, fast));
    }
    Ok(y)
}

/// The gradient slices one (batch, group) task owns.
struct GroupGrads<'a> {
    u: &'a mut [f32],
    delta: &'a mut [f32],
    a: &'a mut [f32],
    b: &'a mut [f32],
    c: &'a mut [f32],
    d: &'a mut [f32],
}

#[allow(clippy::needless_range_loop)]
fn group_backward(
    s: ScanShape,
    inp: &ScanInputs<'_>,
    dy: &[f32],
    bg: usize,
    mut out: GroupGrads<'_>,
    fast: bool,
) {
    let (l, n) = (s.len, s.state);
    let batch = bg / s.groups;
    let mut first = 0;
    #[cfg(target_arch = "x86_64")]
    if fast {
        let mut scratch = avx2::Scratch::default();
        while first + avx2::BLOCK <= s.channels {
            // SAFETY: `fast` is only set when the CPU has AVX2 and FMA.
            unsafe { avx2::block_backward(s, inp, dy, bg, first, &mut out, &mut scratch) };
            first += avx2::BLOCK;
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = fast;
    let mut states = vec![0.0f32; l * n];
    let mut h = vec![0.0f32; n];
    let mut y = vec![0.0f32; l];
    let mut grad_h = vec![0.0f32; n];
    for j in first..s.channels {
        let ch = channel(s, inp, bg, j);
        let seq = (batch * s.total_channels() + (bg % s.groups) * s.channels + j) * l;
        // Recompute the states rather than keeping them from the forward: [L, N] per channel
        // is small, all channels' would not be.
        channel_forward(&ch, &mut y, &mut h, Some(&mut states));
        let dyc = &dy[seq..seq + l];
        let duc = &mut out.u[j * l..(j + 1) * l];
        let ddc = &mut out.delta[j * l..(j + 1) * l];
        let dac = &mut out.a[j * n..(j + 1) * n];
        grad_h.fill(0.0);
        let mut d_skip = 0.0f32;
        // g_t = ∂L/∂h_t = C_t dy_t + exp(Δ_{t+1} A) ⊙ g_{t+1}, run from t = L − 1 down.
        for t in (0..l).rev() {
            let (dt, ut, gy) = (ch.delta[t], ch.u[t], dyc[t]);
            let bt = &ch.b[t * n..(t + 1) * n];
            let ct = &ch.c[t * n..(t + 1) * n];
            let ht = &states[t * n..(t + 1) * n];
            let dbt = &mut out.b[t * n..(t + 1) * n];
            let dct = &mut out.c[t * n..(t + 1) * n];
            // Partial sums in LANES, as in the forward, so the state loop vectorises.
            let mut d_u = [0.0f32; LANES];
            let mut d_dt = [0.0f32; LANES];
            for i in 0..n {
                let l = i % LANES;
                let gh = grad_h[i] + ct[i] * gy;
                let decay = exp_neg(dt * ch.a[i]);
                let h_prev = if t > 0 { states[(t - 1) * n + i] } else { 0.0 };
                dct[i] += gy * ht[i];
                dbt[i] += gh * dt * ut;
                d_u[l] += gh * dt * bt[i];
                let dh_prev = gh * decay * h_prev;
                d_dt[l] += dh_prev * ch.a[i] + gh * bt[i] * ut;
                dac[i] += dh_prev * dt;
                grad_h[i] = gh * decay;
            }
            let (d_u, d_dt): (f32, f32) = (d_u.iter().sum(), d_dt.iter().sum());
            duc[t] = d_u + ch.d * gy;
            ddc[t] = d_dt;
            d_skip += gy * ut;
        }
        out.d[j] += d_skip;
    }
}

/// The backward scan: gradients of every input given ∂loss/∂y (shape [B, K·E, L]).
pub fn selective_scan_backward(inp: &ScanInputs<'_>, dy: &[f32]) -> Result<ScanGrads, ScanError> {
    selective_scan_backward_with(inp, dy, has_avx2())
}

/// The backward scan, on the AVX2 kernel if `fast` (and the CPU has it) or the portable one.
pub(crate) fn selective_scan_backward_with(
    inp: &ScanInputs<'_>,
    dy: &[f32],
    fast: bool,
) -> Result<ScanGrads, ScanError> {
    inp.check()?;
    let fast = fast && has_avx2();
    let s = inp.shape;
    if dy.len() != s.seq_len() {
        return Err(ScanError {
            name: "dy",
            got: dy.len(),
            want: s.seq_len(),
            shape: s,
        });
    }
    let (l, n, e) = (s.len, s.state, s.channels);
    let mut du = vec![0.0f32; s.seq_len()];
    let mut ddelta = vec![0.0f32; s.seq_len()];
    let mut db = vec![0.0f32; s.bc_len()];
    let mut dc = vec![0.0f32; s.bc_len()];
    // A and D are shared across the batch: one copy per batch element, summed afterwards.
    let mut da_b = vec![0.0f32; s.batch * s.a_len()];
    let mut dd_b = vec![0.0f32; s.batch * s.total_channels()];
    if e * l > 0 && n > 0 {
        du.par_chunks_mut(e * l)
            .zip(ddelta.par_chunks_mut(e * l))
            .zip(db.par_chunks_mut(l * n).zip(dc.par_chunks_mut(l * n)))
            .zip(da_b.par_chunks_mut(e * n).zip(dd_b.par_chunks_mut(e)))
            .enumerate()
            .for_each(|(bg, (((u, delta), (b, c)), (a, d)))| {
                let out = GroupGrads {
                    u,
                    delta,
                    a,
                    b,
                    c,
                    d,
                };
                group_backward(s, inp, dy, bg, out, fast)
            });
    }
    let mut da = vec![0.0f32; s.a_len()];
    for chunk in da_b.chunks(s.a_len().max(1)) {
        da.iter_mut().zip(chunk).for_each(|(x, y)| *x += y);
    }
    let mut dd = vec![0.0f32; s.total_channels()];
    for chunk in dd_b.chunks(s.total_channels().max(1)) {
        dd.iter_mut().zip(chunk).for_each(|(x, y)| *x += y);
    }
    Ok(ScanGrads {
        u: du,
        delta: ddelta,
        a: da,
        b: db,
        c: dc,
        d: dd,
    })
}

#[cfg(test)]
mod tests;
