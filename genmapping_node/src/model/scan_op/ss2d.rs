//! SS2D's four scan orders over an H×W map, applied to host buffers: the op takes the map and
//! the per-direction projections in row-major positions and builds each direction's sequence
//! here, so Burn never materializes the transposed, flipped and stacked copies (and their
//! inverses on the way back).

/// Scan directions of SS2D.
pub const DIRECTIONS: usize = 4;

/// Row-major positions of every scan step, per direction: row-major, column-major, and both
/// reversed (the order of `vss::Ss2d`).
#[derive(Debug, Clone)]
pub struct Ss2dOrders {
    pos: [Vec<u32>; DIRECTIONS],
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
        Self {
            pos: [rows.clone(), cols.clone(), rev(&rows), rev(&cols)],
        }
    }

    /// Sequence length H·W.
    pub fn len(&self) -> usize {
        self.pos[0].len()
    }

    /// Whether the map is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// `[B, E, L]` (row-major) → `[B, K·E, L]`, direction k's copy in its scan order.
    pub fn gather_map(&self, x: &[f32], batch: usize, channels: usize) -> Vec<f32> {
        let l = self.len();
        let mut out = vec![0.0; batch * DIRECTIONS * channels * l];
        for b in 0..batch {
            for (k, pos) in self.pos.iter().enumerate() {
                for e in 0..channels {
                    let src = &x[(b * channels + e) * l..][..l];
                    let dst = &mut out[((b * DIRECTIONS + k) * channels + e) * l..][..l];
                    for (d, &p) in dst.iter_mut().zip(pos) {
                        *d = src[p as usize];
                    }
                }
            }
        }
        out
    }

    /// `[B, K·E, L]` in scan orders → `[B, E, L]` row-major, summed over directions.
    pub fn scatter_sum(&self, y: &[f32], batch: usize, channels: usize) -> Vec<f32> {
        let l = self.len();
        let mut out = vec![0.0; batch * channels * l];
        for b in 0..batch {
            for (k, pos) in self.pos.iter().enumerate() {
                for e in 0..channels {
                    let src = &y[((b * DIRECTIONS + k) * channels + e) * l..][..l];
                    let dst = &mut out[(b * channels + e) * l..][..l];
                    for (&v, &p) in src.iter().zip(pos) {
                        dst[p as usize] += v;
                    }
                }
            }
        }
        out
    }

    /// `[B, K·E, L]` in row-major positions → the same shape in each direction's scan order.
    pub fn gather_seq(&self, x: &[f32], batch: usize, channels: usize) -> Vec<f32> {
        self.per_row(x, batch, channels, |dst, src, pos| {
            for (d, &p) in dst.iter_mut().zip(pos) {
                *d = src[p as usize];
            }
        })
    }

    /// The inverse of [`Self::gather_seq`].
    pub fn scatter_seq(&self, x: &[f32], batch: usize, channels: usize) -> Vec<f32> {
        self.per_row(x, batch, channels, |dst, src, pos| {
            for (&v, &p) in src.iter().zip(pos) {
                dst[p as usize] = v;
            }
        })
    }

    fn per_row(
        &self,
        x: &[f32],
        batch: usize,
        channels: usize,
        f: impl Fn(&mut [f32], &[f32], &[u32]),
    ) -> Vec<f32> {
        let l = self.len();
        let mut out = vec![0.0; x.len()];
        for b in 0..batch {
            for (k, pos) in self.pos.iter().enumerate() {
                for e in 0..channels {
                    let at = ((b * DIRECTIONS + k) * channels + e) * l;
                    f(&mut out[at..at + l], &x[at..at + l], pos);
                }
            }
        }
        out
    }

    /// `[B, K, N, L]` (channel-major, row-major positions) → `[B, K, L, N]` (time-major, scan
    /// order), the layout the kernel reads B_t and C_t in.
    pub fn gather_bc(&self, x: &[f32], batch: usize, state: usize) -> Vec<f32> {
        let l = self.len();
        let mut out = vec![0.0; x.len()];
        for b in 0..batch {
            for (k, pos) in self.pos.iter().enumerate() {
                let base = (b * DIRECTIONS + k) * state * l;
                for (t, &p) in pos.iter().enumerate() {
                    for n in 0..state {
                        out[base + t * state + n] = x[base + n * l + p as usize];
                    }
                }
            }
        }
        out
    }

    /// The inverse of [`Self::gather_bc`].
    pub fn scatter_bc(&self, g: &[f32], batch: usize, state: usize) -> Vec<f32> {
        let l = self.len();
        let mut out = vec![0.0; g.len()];
        for b in 0..batch {
            for (k, pos) in self.pos.iter().enumerate() {
                let base = (b * DIRECTIONS + k) * state * l;
                for (t, &p) in pos.iter().enumerate() {
                    for n in 0..state {
                        out[base + n * l + p as usize] = g[base + t * state + n];
                    }
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orders_visit_every_cell_once_as_ss2d_defines_them() {
        let o = Ss2dOrders::new(2, 3);
        assert_eq!(o.pos[0], [0, 1, 2, 3, 4, 5]);
        assert_eq!(o.pos[1], [0, 3, 1, 4, 2, 5]);
        assert_eq!(o.pos[2], [5, 4, 3, 2, 1, 0]);
        assert_eq!(o.pos[3], [5, 2, 4, 1, 3, 0]);
    }

    #[test]
    fn scatters_invert_gathers() {
        let o = Ss2dOrders::new(3, 5);
        let (b, e, n, l) = (2, 3, 4, 15);
        let seq: Vec<f32> = (0..b * DIRECTIONS * e * l).map(|i| i as f32).collect();
        assert_eq!(o.scatter_seq(&o.gather_seq(&seq, b, e), b, e), seq);
        let bc: Vec<f32> = (0..b * DIRECTIONS * n * l).map(|i| i as f32).collect();
        assert_eq!(o.scatter_bc(&o.gather_bc(&bc, b, n), b, n), bc);
        // Every direction holds the whole map: summing them back gives 4·x.
        let map: Vec<f32> = (0..b * e * l).map(|i| i as f32).collect();
        let back = o.scatter_sum(&o.gather_map(&map, b, e), b, e);
        assert!(back.iter().zip(&map).all(|(y, x)| *y == 4.0 * x));
    }
}
