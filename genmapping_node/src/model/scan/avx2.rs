//! The scan over eight channels at once in AVX2 registers, one channel per lane.
//!
//! Lanes over channels rather than over the state: a group's channels share B_t and C_t (a
//! broadcast each), every lane has its own Δ and A, and y_t needs no horizontal sum. The
//! compiler left the lane-over-state loop of the portable path scalar (objdump showed no ymm),
//! so this is written with intrinsics, exp included.

use std::arch::x86_64::*;

use super::{GroupGrads, ScanInputs, ScanShape};

/// Channels per block: one AVX register of f32.
pub(super) const BLOCK: usize = 8;

/// `exp(x)` for x ≤ 0 lane-wise; the same Cody–Waite reduction and degree-6 polynomial as
/// `super::exp_neg`.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn exp_neg8(x: __m256) -> __m256 {
    {
        let x = _mm256_max_ps(x, _mm256_set1_ps(-87.0));
        let magic = _mm256_set1_ps(12_582_912.0);
        let kk = _mm256_fmadd_ps(x, _mm256_set1_ps(std::f32::consts::LOG2_E), magic);
        let k = _mm256_sub_ps(kk, magic);
        let r = _mm256_fnmadd_ps(k, _mm256_set1_ps(0.693_145_75), x);
        let r = _mm256_fnmadd_ps(k, _mm256_set1_ps(1.428_606_8e-6), r);
        let mut p = _mm256_set1_ps(1.0 / 720.0);
        for coef in [1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0, 1.0] {
            p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(coef));
        }
        let bits = _mm256_sub_epi32(_mm256_castps_si256(kk), _mm256_castps_si256(magic));
        let scale = _mm256_slli_epi32(_mm256_add_epi32(bits, _mm256_set1_epi32(127)), 23);
        _mm256_mul_ps(p, _mm256_castsi256_ps(scale))
    }
}

/// The sum of the eight lanes.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn hsum(v: __m256) -> f32 {
    {
        let s = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
        let s = _mm_add_ps(s, _mm_movehl_ps(s, s));
        let s = _mm_add_ss(s, _mm_movehdup_ps(s));
        _mm_cvtss_f32(s)
    }
}

/// Per-block working buffers, time-major with the eight channels of a step contiguous.
#[derive(Default)]
pub(super) struct Scratch {
    /// u, `[L, 8]`.
    u: Vec<f32>,
    /// Δ, `[L, 8]`.
    delta: Vec<f32>,
    /// y, `[L, 8]`.
    out: Vec<f32>,
    out2: Vec<f32>,
    states: Vec<f32>,
}

/// Where the eight channels starting at `j0` of (batch, group) `bg` live.
struct Block<'a> {
    /// Offsets of each channel's sequence in u/Δ/y (`[B, K·E, L]`).
    seq: [usize; BLOCK],
    /// A rows, lane-interleaved: `a[i * 8 + lane]`.
    a: Vec<f32>,
    /// Skips D.
    d: [f32; BLOCK],
    /// The group's B and C, `[L, N]`.
    b: &'a [f32],
    c: &'a [f32],
}

fn block<'a>(s: ScanShape, inp: &ScanInputs<'a>, bg: usize, j0: usize) -> Block<'a> {
    let (l, n) = (s.len, s.state);
    let (batch, g) = (bg / s.groups, bg % s.groups);
    let first = g * s.channels + j0;
    let seq = std::array::from_fn(|c| (batch * s.total_channels() + first + c) * l);
    Block {
        seq,
        a: lane_interleaved(&inp.a[first * n..(first + BLOCK) * n], n),
        d: std::array::from_fn(|c| inp.d[first + c]),
        b: &inp.b[bg * l * n..(bg + 1) * l * n],
        c: &inp.c[bg * l * n..(bg + 1) * l * n],
    }
}

/// Eight channels' A rows (`[8, N]`) as `[N, 8]`, one lane per channel.
fn lane_interleaved(rows: &[f32], n: usize) -> Vec<f32> {
    let mut a = vec![0.0; n * BLOCK];
    for c in 0..BLOCK {
        for i in 0..n {
            a[i * BLOCK + c] = rows[c * n + i];
        }
    }
    a
}

/// Gathers the block's channels of `src` (`[B, K·E, L]`) into `dst` as `[L, 8]`.
fn interleave(src: &[f32], seq: &[usize; BLOCK], l: usize, dst: &mut Vec<f32>) {
    dst.resize(l * BLOCK, 0.0);
    for (c, &o) in seq.iter().enumerate() {
        for (t, &v) in src[o..o + l].iter().enumerate() {
            dst[t * BLOCK + c] = v;
        }
    }
}

/// Scatters `[L, 8]` back to the channels' rows `rows[c * l..]` of a group-local buffer.
fn deinterleave(src: &[f32], l: usize, rows: &mut [f32]) {
    for c in 0..BLOCK {
        for (t, v) in rows[c * l..(c + 1) * l].iter_mut().enumerate() {
            *v = src[t * BLOCK + c];
        }
    }
}

/// The block's A rows as registers, one per state.
#[target_feature(enable = "avx2,fma")]
fn a_lanes(blk: &Block<'_>, n: usize) -> Vec<__m256> {
    blk.a
        .chunks_exact(BLOCK)
        .take(n)
        // SAFETY: each chunk holds exactly eight floats.
        .map(|row| unsafe { _mm256_loadu_ps(row.as_ptr()) })
        .collect()
}

/// Gathers the block's inputs into `sc` and runs the forward recurrence (see
/// [`run_forward`]); returns the block and its A registers.
#[target_feature(enable = "avx2,fma")]
unsafe fn gather_and_forward<'a>(
    s: ScanShape,
    inp: &ScanInputs<'a>,
    bg: usize,
    j0: usize,
    sc: &mut Scratch,
    keep: bool,
) -> (Block<'a>, Vec<__m256>) {
    let (l, n) = (s.len, s.state);
    let blk = block(s, inp, bg, j0);
    let av = a_lanes(&blk, n);
    interleave(inp.u, &blk.seq, l, &mut sc.u);
    interleave(inp.delta, &blk.seq, l, &mut sc.delta);
    sc.out.resize(l * BLOCK, 0.0);
    let states = if keep {
        sc.states.resize(l * n * BLOCK, 0.0);
        Some(&mut sc.states[..])
    } else {
        None
    };
    let io = Lanes {
        u: &sc.u,
        delta: &sc.delta,
        out: &mut sc.out,
    };
    // SAFETY: the caller has checked the CPU features this function is compiled for.
    unsafe { run_forward(n, l, &blk, &av, io, states) };
    (blk, av)
}

/// The recurrence's per-step vectors of eight channels, `[L, 8]` in scan order: u and Δ in,
/// y out.
pub(super) struct Lanes<'a> {
    /// u.
    pub(super) u: &'a [f32],
    /// Δ, after softplus.
    pub(super) delta: &'a [f32],
    /// y.
    pub(super) out: &'a mut [f32],
}

/// Runs the forward recurrence over `io`, writing y into `io.out` and every h_t into `states`
/// (`[L, N, 8]`) if given.
///
/// # Panics
/// If a buffer is shorter than L steps need.
#[target_feature(enable = "avx2,fma")]
unsafe fn run_forward(
    n: usize,
    l: usize,
    blk: &Block<'_>,
    av: &[__m256],
    io: Lanes<'_>,
    mut states: Option<&mut [f32]>,
) {
    if l == 0 {
        return;
    }
    assert!(
        io.u.len() >= l * BLOCK
            && io.delta.len() >= l * BLOCK
            && io.out.len() >= l * BLOCK
            && blk.b.len() >= l * n
            && blk.c.len() >= l * n
            && av.len() >= n
            && states.as_ref().is_none_or(|h| h.len() >= l * n * BLOCK),
        "run_forward: buffers do not fit L = {l}, N = {n}"
    );
    let keep = states.is_some();
    let mut h = vec![_mm256_setzero_ps(); n];
    // SAFETY (all loads and stores below): the lengths were checked above, and t < l, i < n.
    unsafe {
        let dv = _mm256_loadu_ps(blk.d.as_ptr());
        let (up, dp, yp) = (io.u.as_ptr(), io.delta.as_ptr(), io.out.as_mut_ptr());
        let sp = states
            .as_mut()
            .map_or(std::ptr::null_mut(), |h| h.as_mut_ptr());
        for t in 0..l {
            let dt = _mm256_loadu_ps(dp.add(t * BLOCK));
            let u = _mm256_loadu_ps(up.add(t * BLOCK));
            let dtu = _mm256_mul_ps(dt, u);
            let mut acc = _mm256_mul_ps(dv, u);
            let (bt, ct) = (blk.b.as_ptr().add(t * n), blk.c.as_ptr().add(t * n));
            for i in 0..n {
                let decay = exp_neg8(_mm256_mul_ps(dt, av[i]));
                let hi =
                    _mm256_fmadd_ps(decay, h[i], _mm256_mul_ps(dtu, _mm256_set1_ps(*bt.add(i))));
                h[i] = hi;
                acc = _mm256_fmadd_ps(_mm256_set1_ps(*ct.add(i)), hi, acc);
                if keep {
                    _mm256_storeu_ps(sp.add((t * n + i) * BLOCK), hi);
                }
            }
            _mm256_storeu_ps(yp.add(t * BLOCK), acc);
        }
    }
}

/// Forward scan of eight channels over `io`: A rows `a` (`[8, N]`), skips `d`, and their
/// group's time-major B and C (`[L, N]`).
///
/// # Panics
/// If a buffer does not fit L = `io.u.len() / 8` and N = `n`.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn forward_lanes(
    n: usize,
    a: &[f32],
    d: &[f32],
    b: &[f32],
    c: &[f32],
    io: Lanes<'_>,
) {
    let l = io.u.len() / BLOCK;
    assert!(
        a.len() == BLOCK * n
            && d.len() == BLOCK
            && b.len() == l * n
            && c.len() == l * n
            && io.u.len() == l * BLOCK
            && io.delta.len() == l * BLOCK
            && io.out.len() == l * BLOCK,
        "forward_lanes: buffers do not fit L = {l}, N = {n}"
    );
    let blk = Block {
        seq: [0; BLOCK],
        a: lane_interleaved(a, n),
        d: std::array::from_fn(|i| d[i]),
        b,
        c,
    };
    let av = a_lanes(&blk, n);
    // SAFETY: the caller has checked the CPU features; run_forward checks the lengths.
    unsafe { run_forward(n, l, &blk, &av, io, None) };
}

/// Forward scan of the eight channels from `j0` of (batch, group) `bg` into the group's y.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn block_forward(
    s: ScanShape,
    inp: &ScanInputs<'_>,
    bg: usize,
    j0: usize,
    y: &mut [f32],
    sc: &mut Scratch,
) {
    let l = s.len;
    // SAFETY: the caller has checked the CPU features this function is compiled for.
    unsafe { gather_and_forward(s, inp, bg, j0, sc, false) };
    deinterleave(&sc.out, l, &mut y[j0 * l..(j0 + BLOCK) * l]);
}

/// Backward scan of the eight channels from `j0` of (batch, group) `bg`, accumulating into
/// the group's gradient slices.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn block_backward(
    s: ScanShape,
    inp: &ScanInputs<'_>,
    dy: &[f32],
    bg: usize,
    j0: usize,
    out: &mut GroupGrads<'_>,
    sc: &mut Scratch,
) {
    let (l, n) = (s.len, s.state);
    // SAFETY: the caller has checked the CPU features.
    let (blk, av) = unsafe { gather_and_forward(s, inp, bg, j0, sc, true) };
    // The forward's y is not needed: reuse its buffer for dy, then for ∂u; out2 takes ∂Δ.
    interleave(dy, &blk.seq, l, &mut sc.out);
    sc.out2.resize(l * BLOCK, 0.0);
    let mut carry = vec![_mm256_setzero_ps(); n];
    let mut da = vec![_mm256_setzero_ps(); n];
    // SAFETY: as in `run_forward`; out.b and out.c hold l·n values.
    unsafe {
        let dv = _mm256_loadu_ps(blk.d.as_ptr());
        let mut dd = _mm256_setzero_ps();
        let zero = _mm256_setzero_ps();
        let (up, dp, gp, dup, sp) = (
            sc.u.as_ptr(),
            sc.delta.as_ptr(),
            sc.out.as_mut_ptr(),
            sc.out2.as_mut_ptr(),
            sc.states.as_ptr(),
        );
        let (dbp, dcp) = (out.b.as_mut_ptr(), out.c.as_mut_ptr());
        // g_t = ∂L/∂h_t = C_t dy_t + exp(Δ_{t+1} A) ⊙ g_{t+1}, run from t = L − 1 down.
        for t in (0..l).rev() {
            let dt = _mm256_loadu_ps(dp.add(t * BLOCK));
            let u = _mm256_loadu_ps(up.add(t * BLOCK));
            let gy = _mm256_loadu_ps(gp.add(t * BLOCK));
            let dtu = _mm256_mul_ps(dt, u);
            let mut d_u = _mm256_mul_ps(dv, gy);
            let mut d_dt = zero;
            let (bt, ct) = (blk.b.as_ptr().add(t * n), blk.c.as_ptr().add(t * n));
            for i in 0..n {
                let bs = _mm256_set1_ps(*bt.add(i));
                let gh = _mm256_fmadd_ps(_mm256_set1_ps(*ct.add(i)), gy, carry[i]);
                let decay = exp_neg8(_mm256_mul_ps(dt, av[i]));
                let ht = _mm256_loadu_ps(sp.add((t * n + i) * BLOCK));
                let h_prev = if t > 0 {
                    _mm256_loadu_ps(sp.add(((t - 1) * n + i) * BLOCK))
                } else {
                    zero
                };
                *dcp.add(t * n + i) += hsum(_mm256_mul_ps(gy, ht));
                *dbp.add(t * n + i) += hsum(_mm256_mul_ps(gh, dtu));
                d_u = _mm256_fmadd_ps(_mm256_mul_ps(gh, dt), bs, d_u);
                let dh_prev = _mm256_mul_ps(_mm256_mul_ps(gh, decay), h_prev);
                d_dt = _mm256_fmadd_ps(dh_prev, av[i], d_dt);
                d_dt = _mm256_fmadd_ps(_mm256_mul_ps(gh, bs), u, d_dt);
                da[i] = _mm256_fmadd_ps(dh_prev, dt, da[i]);
                carry[i] = _mm256_mul_ps(gh, decay);
            }
            dd = _mm256_fmadd_ps(gy, u, dd);
            // dy_t is consumed: its slot takes ∂u_t.
            _mm256_storeu_ps(gp.add(t * BLOCK), d_u);
            _mm256_storeu_ps(dup.add(t * BLOCK), d_dt);
        }
        let mut lanes = [0.0f32; BLOCK];
        _mm256_storeu_ps(lanes.as_mut_ptr(), dd);
        for (c, v) in lanes.iter().enumerate() {
            out.d[j0 + c] += v;
        }
        for (i, v) in da.iter().enumerate() {
            _mm256_storeu_ps(lanes.as_mut_ptr(), *v);
            for (c, x) in lanes.iter().enumerate() {
                out.a[(j0 + c) * n + i] += x;
            }
        }
    }
    deinterleave(&sc.out, l, &mut out.u[j0 * l..(j0 + BLOCK) * l]);
    deinterleave(&sc.out2, l, &mut out.delta[j0 * l..(j0 + BLOCK) * l]);
}
