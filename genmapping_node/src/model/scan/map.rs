//! SS2D's four-direction scan over a channels-last map, with Δ's low-rank projection and its
//! softplus inside the kernel.
//!
//! The network hands over the map `u` and the per-position projections (dt, B, C of every
//! direction) as they come out of its linear layers, channels last. Each task takes eight
//! channels (one AVX2 block) of one batch element, and for each direction gathers their u in
//! scan order, forms Δ = softplus(b_Δ + W_Δ dt) for them, runs the recurrence and adds y back at
//! the row-major positions. No `[K·E, L]` tensor of u, Δ or y is ever materialized: reading
//! such tensors back and reordering them on the host costs 6–14 ms of a ~14 ms op at stride 4
//! (timed laps on a 2-core machine), and Burn's Δ projection another ~2 ms.
//!
//! Every entry point takes the [`Ss2dOrders`] of the map, so that a forward and its backward
//! build them once.
//!
//! The backward lays the inputs out as the kernel's sequences ([`map_sequences`]), runs
//! [`selective_scan_backward`] and folds the gradients back onto the map, the projections and
//! W_Δ, b_Δ.

use rayon::prelude::*;

#[cfg(target_arch = "x86_64")]
use super::avx2::BLOCK;
use super::softplus::{softplus_grad_in_place, softplus_in_place};
use super::{
    Channel, ScanBuffers, ScanError, ScanShape, channel_forward, has_avx2, selective_scan_backward,
};

/// Scan directions of SS2D.
pub const DIRECTIONS: usize = 4;

/// Row-major positions of every scan step, per direction: row-major, column-major, and both
/// reversed (the order of `vss::Ss2d`).
#[derive(Debug, Clone)]
pub struct Ss2dOrders {
    height: usize,
    width: usize,
    pos: [Vec<u32>; DIRECTIONS],
    /// The step at which each direction visits each row-major position.
    step: [Vec<u32>; DIRECTIONS],
}

impl Ss2dOrders {
    /// The orders of a `height` × `width` map.
    pub fn new(height: usize, width: usize) -> Self {
        let l = height * width;
        let rows: Vec<u32> = (0..l as u32).collect();
        // Column-major step t = w·H + h visits row-major position h·W + w.
        let cols: Vec<u32> = (0..width)
            .flat_map(|x| (0..height).map(move |y| (y * width + x) as u32))
            .collect();
        let rev = |v: &[u32]| v.iter().rev().copied().collect::<Vec<_>>();
        let pos = [rows.clone(), cols.clone(), rev(&rows), rev(&cols)];
        let step = std::array::from_fn(|k| {
            let mut inv = vec![0u32; l];
            for (t, &p) in pos[k].iter().enumerate() {
                inv[p as usize] = t as u32;
            }
            inv
        });
        Self {
            height,
            width,
            pos,
            step,
        }
    }

    /// Panics unless these are the orders of `shape`'s map: passing another map's orders is a
    /// programming error, not bad input.
    fn assert_fits(&self, shape: MapShape) {
        assert!(
            (self.height, self.width) == (shape.height, shape.width),
            "SS2D orders of a {}×{} map given for a {}×{} map",
            self.height,
            self.width,
            shape.height,
            shape.width
        );
    }

    /// Row-major position of each step of direction `k`.
    pub fn direction(&self, k: usize) -> &[u32] {
        &self.pos[k]
    }

    /// Step of direction `k` at each row-major position (the inverse of [`Self::direction`]).
    pub fn steps(&self, k: usize) -> &[u32] {
        &self.step[k]
    }
}

/// The map and its projections read in scan order: row `t` of direction `k` is the row-major
/// position `orders.direction(k)[t]`.
struct Ordered<'a> {
    inp: &'a MapInputs<'a>,
    orders: &'a Ss2dOrders,
}

impl<'a> Ordered<'a> {
    fn new(inp: &'a MapInputs<'a>, orders: &'a Ss2dOrders) -> Self {
        Self { inp, orders }
    }

    /// u (E values) and direction k's projections (R + 2N) at step t of direction k, batch b.
    #[inline(always)]
    fn step(&self, b: usize, k: usize, t: usize) -> (&'a [f32], &'a [f32]) {
        let s = self.inp.shape;
        let (l, e, pw, pd) = (s.len(), s.channels, s.proj_width(), s.per_direction());
        let row = b * l + self.orders.direction(k)[t] as usize;
        let at = row * pw + k * pd;
        (
            &self.inp.u[row * e..(row + 1) * e],
            &self.inp.proj[at..at + pd],
        )
    }
}

/// Sizes of one SS2D scan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MapShape {
    /// Batch size B.
    pub batch: usize,
    /// Map height H.
    pub height: usize,
    /// Map width W.
    pub width: usize,
    /// Channels E.
    pub channels: usize,
    /// State size N.
    pub state: usize,
    /// Rank R of Δ's projection.
    pub rank: usize,
}

impl MapShape {
    /// Positions L = H·W.
    pub fn len(&self) -> usize {
        self.height * self.width
    }

    /// Whether the map has no positions.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Projection values per direction and position: R + 2N (dt, then B, then C).
    pub fn per_direction(&self) -> usize {
        self.rank + 2 * self.state
    }

    /// Projection values per position: K·(R + 2N).
    pub fn proj_width(&self) -> usize {
        DIRECTIONS * self.per_direction()
    }

    /// The four directions as the kernel's sequences.
    pub fn sequences(&self) -> ScanShape {
        ScanShape {
            batch: self.batch,
            groups: DIRECTIONS,
            channels: self.channels,
            len: self.len(),
            state: self.state,
        }
    }
}

/// The inputs of an SS2D scan, borrowed.
///
/// Layouts: `u` [B, L, E] (channels last, row-major positions); `proj` [B, L, K·(R + 2N)], at
/// each position direction k's dt (R values), B_t and C_t (N each) from k·(R + 2N);
/// `dt_weight` [K, E, R]; `dt_bias` [K, E]; `a` [K·E, N] (negative); `d` [K·E].
#[derive(Debug, Clone, Copy)]
pub struct MapInputs<'a> {
    /// Sizes.
    pub shape: MapShape,
    /// The map.
    pub u: &'a [f32],
    /// Per-position projections.
    pub proj: &'a [f32],
    /// W_Δ.
    pub dt_weight: &'a [f32],
    /// b_Δ.
    pub dt_bias: &'a [f32],
    /// State matrix A.
    pub a: &'a [f32],
    /// Skip D.
    pub d: &'a [f32],
}

/// Owned copies of the inputs of an SS2D scan, in the layouts of [`MapInputs`].
#[derive(Debug, Clone, PartialEq)]
pub struct MapBuffers {
    /// Sizes.
    pub shape: MapShape,
    /// The map.
    pub u: Vec<f32>,
    /// Per-position projections.
    pub proj: Vec<f32>,
    /// W_Δ.
    pub dt_weight: Vec<f32>,
    /// b_Δ.
    pub dt_bias: Vec<f32>,
    /// State matrix A.
    pub a: Vec<f32>,
    /// Skip D.
    pub d: Vec<f32>,
}

impl MapBuffers {
    /// The buffers borrowed as kernel inputs.
    pub fn view(&self) -> MapInputs<'_> {
        MapInputs {
            shape: self.shape,
            u: &self.u,
            proj: &self.proj,
            dt_weight: &self.dt_weight,
            dt_bias: &self.dt_bias,
            a: &self.a,
            d: &self.d,
        }
    }
}

/// Gradients of an SS2D scan with respect to every input, in the inputs' layouts.
#[derive(Debug, Clone, PartialEq)]
pub struct MapGrads {
    /// ∂loss/∂u.
    pub u: Vec<f32>,
    /// ∂loss/∂proj.
    pub proj: Vec<f32>,
    /// ∂loss/∂W_Δ.
    pub dt_weight: Vec<f32>,
    /// ∂loss/∂b_Δ.
    pub dt_bias: Vec<f32>,
    /// ∂loss/∂A.
    pub a: Vec<f32>,
    /// ∂loss/∂D.
    pub d: Vec<f32>,
}

impl MapInputs<'_> {
    fn check(&self) -> Result<(), ScanError> {
        let s = self.shape;
        let (ke, pl) = (DIRECTIONS * s.channels, s.batch * s.len());
        for (name, got, want) in [
            ("u", self.u.len(), pl * s.channels),
            ("proj", self.proj.len(), pl * s.proj_width()),
            ("dt_weight", self.dt_weight.len(), ke * s.rank),
            ("dt_bias", self.dt_bias.len(), ke),
            ("a", self.a.len(), ke * s.state),
            ("d", self.d.len(), ke),
        ] {
            if got != want {
                return Err(ScanError {
                    name,
                    got,
                    want,
                    shape: s.sequences(),
                });
            }
        }
        Ok(())
    }

    /// Δ's pre-activation b_Δ + W_Δ dt of channel `ke` (of K·E) for the projections `pr`.
    #[inline(always)]
    fn delta_raw(&self, ke: usize, pr: &[f32]) -> f32 {
        let r = self.shape.rank;
        let w = &self.dt_weight[ke * r..(ke + 1) * r];
        w.iter()
            .zip(pr)
            .fold(self.dt_bias[ke], |acc, (w, x)| acc + w * x)
    }
}

/// B_t and C_t of every (batch, direction) in scan order, time-major: [B, K, L, N] each.
fn gather_bc(ord: &Ordered<'_>) -> (Vec<f32>, Vec<f32>) {
    let s = ord.inp.shape;
    let (l, n, r) = (s.len(), s.state, s.rank);
    let group = l * n;
    let mut b_seq = vec![0.0; s.batch * DIRECTIONS * group];
    let mut c_seq = vec![0.0; b_seq.len()];
    if group == 0 {
        return (b_seq, c_seq);
    }
    // One task per (batch, direction): each writes its own [L, N] of both.
    b_seq
        .par_chunks_mut(group)
        .zip(c_seq.par_chunks_mut(group))
        .enumerate()
        .for_each(|(bk, (bs, cs))| {
            let (b, k) = (bk / DIRECTIONS, bk % DIRECTIONS);
            for t in 0..l {
                let (_, pr) = ord.step(b, k, t);
                bs[t * n..][..n].copy_from_slice(&pr[r..r + n]);
                cs[t * n..][..n].copy_from_slice(&pr[r + n..r + 2 * n]);
            }
        });
    (b_seq, c_seq)
}

/// The forward scan: y [B, L, E], the sum of the four directions' outputs at row-major
/// positions.
///
/// # Panics
/// If `orders` are not those of the inputs' map.
pub fn map_forward(inp: &MapInputs<'_>, orders: &Ss2dOrders) -> Result<Vec<f32>, ScanError> {
    inp.check()?;
    let s = inp.shape;
    orders.assert_fits(s);
    let (l, e) = (s.len(), s.channels);
    let mut y = vec![0.0f32; s.batch * l * e];
    if y.is_empty() || s.state == 0 {
        return Ok(y);
    }
    let ord = Ordered::new(inp, orders);
    let (b_seq, c_seq) = gather_bc(&ord);
    let group = l * s.state;
    // AVX2 takes the channels in blocks of eight, the portable kernel the rest one by one.
    let blocks = if has_avx2() { e / BLOCK } else { 0 };
    let width = blocks * BLOCK;
    // One staging task per (batch, direction) reads each position's u and dt once,
    // for all its blocks, in scan order: staged per block, those reads would miss the cache at
    // every step of the column-major directions (~60 % of the staging's time, `perf annotate`).
    // Then a task per (batch, block) scans the four directions and sums them at row-major
    // positions in its own accumulator, which stays in cache: summing all directions' blocks
    // per position afterwards reads 4 · blocks scattered streams (~4 % of a frame in perf).
    let sums: Vec<Vec<[f32; BLOCK]>> = if blocks > 0 {
        let staged: Vec<Staged> = (0..s.batch * DIRECTIONS)
            .into_par_iter()
            .map(|bk| Staged::new(&ord, bk / DIRECTIONS, bk % DIRECTIONS, blocks))
            .collect();
        (0..s.batch * blocks)
            .into_par_iter()
            .map(|i| {
                let (b, blk) = (i / blocks, i % blocks);
                let mut acc = vec![[0.0f32; BLOCK]; l];
                let mut ys = vec![[0.0f32; BLOCK]; l];
                for k in 0..DIRECTIONS {
                    let at = (b * DIRECTIONS + k) * group;
                    let bc = (&b_seq[at..at + group], &c_seq[at..at + group]);
                    staged[b * DIRECTIONS + k].scan(inp, bc, blk, &mut ys);
                    for (&p, v) in orders.direction(k).iter().zip(&ys) {
                        let a = &mut acc[p as usize];
                        for c in 0..BLOCK {
                            a[c] += v[c];
                        }
                    }
                }
                acc
            })
            .collect()
    } else {
        Vec::new()
    };
    let singles: Vec<Vec<f32>> = if width < e {
        let ctx = Singles {
            ord: &ord,
            b_seq: &b_seq,
            c_seq: &c_seq,
        };
        (0..s.batch)
            .flat_map(|b| (width..e).map(move |j| (b, j)))
            .collect::<Vec<_>>()
            .into_par_iter()
            .map(|(b, j)| ctx.channel(b, j))
            .collect()
    } else {
        Vec::new()
    };
    // Interleave the blocks and the single channels back into [B, L, E]; a few dozen
    // positions per task keep rayon's overhead off the copies.
    y.par_chunks_mut(e)
        .with_min_len(64)
        .enumerate()
        .for_each(|(bp, row)| {
            let (b, p) = (bp / l, bp % l);
            let (lanes, _) = row[..width].as_chunks_mut::<BLOCK>();
            for (o, acc) in lanes.iter_mut().zip(&sums[b * blocks..(b + 1) * blocks]) {
                *o = acc[p];
            }
            for (j, o) in row[width..].iter_mut().enumerate() {
                *o = singles[b * (e - width) + j][p];
            }
        });
    Ok(y)
}

/// Blocks are an AVX2 notion; elsewhere there are none.
#[cfg(not(target_arch = "x86_64"))]
const BLOCK: usize = 8;

/// One direction of one batch element, staged for the AVX2 kernel's blocks of eight channels.
struct Staged {
    /// The direction.
    k: usize,
    /// u per block in scan order, `[blocks, L, 8]`.
    u: Vec<[f32; BLOCK]>,
    /// Δ (after softplus) likewise.
    delta: Vec<[f32; BLOCK]>,
}

impl Staged {
    /// Direction `k` of batch element `b` over channels `0..blocks·8`.
    fn new(ord: &Ordered<'_>, b: usize, k: usize, blocks: usize) -> Self {
        let (inp, s) = (ord.inp, ord.inp.shape);
        let (l, e, r) = (s.len(), s.channels, s.rank);
        let ke = k * e;
        // W_Δ transposed to [blocks, R, 8] and b_Δ to [blocks, 8], so that Δ's eight lanes of
        // a block are one vector each.
        let w: Vec<[f32; BLOCK]> = (0..blocks * r)
            .map(|i| {
                let (blk, q) = (i / r, i % r);
                std::array::from_fn(|c| inp.dt_weight[(ke + blk * BLOCK + c) * r + q])
            })
            .collect();
        let bias: Vec<[f32; BLOCK]> = (0..blocks)
            .map(|blk| std::array::from_fn(|c| inp.dt_bias[ke + blk * BLOCK + c]))
            .collect();
        let mut st = Self {
            k,
            u: vec![[0.0; BLOCK]; blocks * l],
            delta: vec![[0.0; BLOCK]; blocks * l],
        };
        for t in 0..l {
            let (row, pr) = ord.step(b, k, t);
            // Fixed-size arrays: the copies are single vector moves and Δ's lanes one vector
            // (as slices of run-time length they stayed scalar).
            let (lanes, _) = row[..blocks * BLOCK].as_chunks::<BLOCK>();
            for (blk, lane) in lanes.iter().enumerate() {
                st.u[blk * l + t] = *lane;
                let mut d = bias[blk];
                for (wq, &x) in w[blk * r..(blk + 1) * r].iter().zip(&pr[..r]) {
                    for (d, wc) in d.iter_mut().zip(wq) {
                        *d += wc * x;
                    }
                }
                st.delta[blk * l + t] = d;
            }
        }
        softplus_in_place(st.delta.as_flattened_mut());
        st
    }

    /// y of block `blk` in scan order into `y` (`[L, 8]`), given this direction's B and C in
    /// scan order (`[L, N]` each, from [`gather_bc`]).
    #[cfg(target_arch = "x86_64")]
    fn scan(
        &self,
        inp: &MapInputs<'_>,
        (b, c): (&[f32], &[f32]),
        blk: usize,
        y: &mut [[f32; BLOCK]],
    ) {
        let (l, e, n) = (inp.shape.len(), inp.shape.channels, inp.shape.state);
        let j = self.k * e + blk * BLOCK;
        // SAFETY: blocks are only staged when the CPU has AVX2 and FMA; the kernel checks the
        // buffers' sizes.
        unsafe {
            super::avx2::forward_lanes(
                n,
                &inp.a[j * n..(j + BLOCK) * n],
                &inp.d[j..j + BLOCK],
                b,
                c,
                super::avx2::Lanes {
                    u: self.u[blk * l..(blk + 1) * l].as_flattened(),
                    delta: self.delta[blk * l..(blk + 1) * l].as_flattened(),
                    out: y.as_flattened_mut(),
                },
            )
        };
    }

    #[cfg(not(target_arch = "x86_64"))]
    fn scan(&self, _: &MapInputs<'_>, _: (&[f32], &[f32]), _: usize, _: &mut [[f32; BLOCK]]) {
        unreachable!("AVX2 blocks staged off x86_64")
    }
}

/// What the portable kernel's channels read.
struct Singles<'a> {
    ord: &'a Ordered<'a>,
    b_seq: &'a [f32],
    c_seq: &'a [f32],
}

impl Singles<'_> {
    /// Channel `j` of batch element `b`, summed over the directions: [L].
    fn channel(&self, b: usize, j: usize) -> Vec<f32> {
        let (inp, s) = (self.ord.inp, self.ord.inp.shape);
        let (l, e, n) = (s.len(), s.channels, s.state);
        let mut out = vec![0.0f32; l];
        let (mut u, mut delta, mut y, mut h) =
            (vec![0.0; l], vec![0.0; l], vec![0.0; l], vec![0.0; n]);
        for k in 0..DIRECTIONS {
            let ke = k * e + j;
            let pos = self.ord.orders.direction(k);
            for t in 0..l {
                let (row, pr) = self.ord.step(b, k, t);
                u[t] = row[j];
                delta[t] = inp.delta_raw(ke, pr);
            }
            softplus_in_place(&mut delta);
            let group = (b * DIRECTIONS + k) * l * n;
            let ch = Channel {
                u: &u,
                delta: &delta,
                a: &inp.a[ke * n..(ke + 1) * n],
                b: &self.b_seq[group..group + l * n],
                c: &self.c_seq[group..group + l * n],
                d: inp.d[ke],
            };
            channel_forward(&ch, &mut y, &mut h, None);
            for (&p, v) in pos.iter().zip(&y) {
                out[p as usize] += v;
            }
        }
        out
    }
}

/// The four directions laid out as the kernel's sequences ([`ScanBuffers`], Δ after softplus):
/// what [`map_forward`] scans, materialized, for the backward and for tests.
///
/// # Panics
/// If `orders` are not those of the inputs' map.
pub fn map_sequences(inp: &MapInputs<'_>, orders: &Ss2dOrders) -> Result<ScanBuffers, ScanError> {
    inp.check()?;
    let s = inp.shape;
    orders.assert_fits(s);
    let (l, e) = (s.len(), s.channels);
    let ord = Ordered::new(inp, orders);
    let seq = s.sequences();
    let mut u = vec![0.0; seq.seq_len()];
    let mut delta = vec![0.0; seq.seq_len()];
    if l > 0 {
        // One task per sequence (b, k, channel): its rows of u and Δ are written in order.
        u.par_chunks_mut(l)
            .zip(delta.par_chunks_mut(l))
            .enumerate()
            .for_each(|(row, (us, ds))| {
                let (bk, j) = (row / e, row % e);
                let (b, k) = (bk / DIRECTIONS, bk % DIRECTIONS);
                for (t, (uo, d)) in us.iter_mut().zip(ds.iter_mut()).enumerate() {
                    let (urow, pr) = ord.step(b, k, t);
                    *uo = urow[j];
                    *d = inp.delta_raw(k * e + j, pr);
                }
                softplus_in_place(ds);
            });
    }
    let (b, c) = gather_bc(&ord);
    Ok(ScanBuffers {
        shape: seq,
        u,
        delta,
        a: inp.a.to_vec(),
        b,
        c,
        d: inp.d.to_vec(),
    })
}

/// The backward scan: gradients of every input given ∂loss/∂y ([B, L, E]).
///
/// # Panics
/// If `orders` are not those of the inputs' map.
pub fn map_backward(
    inp: &MapInputs<'_>,
    orders: &Ss2dOrders,
    dy: &[f32],
) -> Result<MapGrads, ScanError> {
    let seq = map_sequences(inp, orders)?;
    let s = inp.shape;
    let (l, e, n, r) = (s.len(), s.channels, s.state, s.rank);
    if dy.len() != inp.u.len() {
        return Err(ScanError {
            name: "dy",
            got: dy.len(),
            want: inp.u.len(),
            shape: seq.shape,
        });
    }
    // y sums the directions, so each one's sequence receives the map's gradient.
    let mut dy_seq = vec![0.0; seq.u.len()];
    if l > 0 {
        dy_seq.par_chunks_mut(l).enumerate().for_each(|(row, out)| {
            let (bk, j) = (row / e, row % e);
            let (b, k) = (bk / DIRECTIONS, bk % DIRECTIONS);
            for (o, &p) in out.iter_mut().zip(orders.direction(k)) {
                *o = dy[(b * l + p as usize) * e + j];
            }
        });
    }
    let mut g = selective_scan_backward(&seq.view(), &dy_seq)?;
    softplus_grad_in_place(&mut g.delta, &seq.delta);
    let ke = DIRECTIONS * e;
    let (pw, pd) = (s.proj_width(), s.per_direction());
    // Sequence (b, k, channel) of a [B, K·E, L] buffer.
    let seq_row = |b: usize, k: usize, j: usize| ((b * DIRECTIONS + k) * e + j) * l;
    // ∂u and ∂proj position by position, in parallel: each position's row of both is written
    // by one task, reading every direction's step at that position.
    let mut du = vec![0.0f32; inp.u.len()];
    let mut dproj = vec![0.0f32; inp.proj.len()];
    if l > 0 && e > 0 {
        du.par_chunks_mut(e)
            .zip(dproj.par_chunks_mut(pw))
            .enumerate()
            .for_each(|(bp, (du, dp))| {
                let (b, p) = (bp / l, bp % l);
                for k in 0..DIRECTIONS {
                    let t = orders.steps(k)[p] as usize;
                    let group = (b * DIRECTIONS + k) * l * n;
                    let (dts, rest) = dp[k * pd..(k + 1) * pd].split_at_mut(r);
                    rest[..n].copy_from_slice(&g.b[group + t * n..][..n]);
                    rest[n..].copy_from_slice(&g.c[group + t * n..][..n]);
                    for (j, du) in du.iter_mut().enumerate() {
                        let at = seq_row(b, k, j) + t;
                        *du += g.u[at];
                        let gd = g.delta[at];
                        let w = &inp.dt_weight[(k * e + j) * r..][..r];
                        for (d, &wq) in dts.iter_mut().zip(w) {
                            *d += gd * wq;
                        }
                    }
                }
            });
    }
    // ∂W_Δ and ∂b_Δ channel by channel, summed over the batch and the steps.
    let mut dw = vec![0.0f32; ke * r];
    let mut dbias = vec![0.0f32; ke];
    if r > 0 {
        dw.par_chunks_mut(r)
            .zip(dbias.par_iter_mut())
            .enumerate()
            .for_each(|(ch, (dwc, db))| {
                let (k, j) = (ch / e, ch % e);
                for b in 0..s.batch {
                    let gd = &g.delta[seq_row(b, k, j)..][..l];
                    for (&gv, &p) in gd.iter().zip(orders.direction(k)) {
                        *db += gv;
                        let x = &inp.proj[(b * l + p as usize) * pw + k * pd..][..r];
                        for (d, &xq) in dwc.iter_mut().zip(x) {
                            *d += gv * xq;
                        }
                    }
                }
            });
    } else {
        for (ch, db) in dbias.iter_mut().enumerate() {
            let (k, j) = (ch / e, ch % e);
            *db = (0..s.batch)
                .map(|b| g.delta[seq_row(b, k, j)..][..l].iter().sum::<f32>())
                .sum();
        }
    }
    Ok(MapGrads {
        u: du,
        proj: dproj,
        dt_weight: dw,
        dt_bias: dbias,
        a: g.a,
        d: g.d,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::scan::selective_scan;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn orders_visit_every_cell_once_as_ss2d_defines_them() {
        let o = Ss2dOrders::new(2, 3);
        assert_eq!(o.direction(0), [0, 1, 2, 3, 4, 5]);
        assert_eq!(o.direction(1), [0, 3, 1, 4, 2, 5]);
        assert_eq!(o.direction(2), [5, 4, 3, 2, 1, 0]);
        assert_eq!(o.direction(3), [5, 2, 4, 1, 3, 0]);
        for k in 0..DIRECTIONS {
            for (t, &p) in o.direction(k).iter().enumerate() {
                assert_eq!(o.steps(k)[p as usize] as usize, t);
            }
        }
    }

    fn random(shape: MapShape, seed: u64) -> MapBuffers {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut v = |n: usize, lo: f32, hi: f32| -> Vec<f32> {
            (0..n).map(|_| rng.random_range(lo..hi)).collect()
        };
        let s = shape;
        let (pl, ke) = (s.batch * s.len(), DIRECTIONS * s.channels);
        MapBuffers {
            shape,
            u: v(pl * s.channels, -1.0, 1.0),
            proj: v(pl * s.proj_width(), -1.0, 1.0),
            dt_weight: v(ke * s.rank, -1.0, 1.0),
            dt_bias: v(ke, -5.0, -1.0),
            a: v(ke * s.state, -8.0, -0.5),
            d: v(ke, -1.0, 1.0),
        }
    }

    /// The fused forward against the materialized sequences through the kernel, summed back.
    fn check_forward(shape: MapShape) {
        let case = random(shape, 7);
        let inp = case.view();
        let orders = Ss2dOrders::new(shape.height, shape.width);
        let y = map_forward(&inp, &orders).unwrap();
        let seq = map_sequences(&inp, &orders).unwrap();
        let ys = selective_scan(&seq.view()).unwrap();
        let (l, e) = (shape.len(), shape.channels);
        let mut want = vec![0.0f32; y.len()];
        for b in 0..shape.batch {
            for k in 0..DIRECTIONS {
                for j in 0..e {
                    let at = ((b * DIRECTIONS + k) * e + j) * l;
                    for (t, &p) in orders.direction(k).iter().enumerate() {
                        want[(b * l + p as usize) * e + j] += ys[at + t];
                    }
                }
            }
        }
        for (i, (g, w)) in y.iter().zip(&want).enumerate() {
            assert!(
                (g - w).abs() <= 1e-5 * w.abs().max(1.0),
                "{shape:?} y[{i}]: {g} vs {w}"
            );
        }
    }

    #[test]
    fn fused_forward_equals_the_materialized_sequences() {
        // 16 channels: two AVX2 blocks; 11: one block and three channels on the portable path.
        for channels in [16, 11, 3] {
            check_forward(MapShape {
                batch: 2,
                height: 5,
                width: 7,
                channels,
                state: 4,
                rank: 2,
            });
        }
    }

    #[test]
    fn buffers_that_do_not_fit_are_refused_by_name() {
        let shape = MapShape {
            batch: 1,
            height: 2,
            width: 3,
            channels: 8,
            state: 2,
            rank: 1,
        };
        let case = random(shape, 1);
        let orders = Ss2dOrders::new(2, 3);
        let mut inp = case.view();
        inp.proj = &inp.proj[1..];
        assert_eq!(map_forward(&inp, &orders).unwrap_err().name, "proj");
        let inp = case.view();
        assert_eq!(
            map_backward(&inp, &orders, &[0.0; 3]).unwrap_err().name,
            "dy"
        );
    }
}
