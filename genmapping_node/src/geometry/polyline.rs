//! Small 2-D helpers over polylines in a ground plane (`map` or `base_link`): arc length,
//! resampling, offsets, distances, the Chamfer distance, simplification, a bucket index.

use nalgebra::Vector2;

/// A point or direction in the ground plane, metres.
pub type V2 = Vector2<f64>;

/// Cumulative arc length at every vertex (first is 0).
pub fn arc_lengths(points: &[V2]) -> Vec<f64> {
    let mut s = Vec::with_capacity(points.len());
    let mut acc = 0.0;
    for (i, p) in points.iter().enumerate() {
        if i > 0 {
            acc += (p - points[i - 1]).norm();
        }
        s.push(acc);
    }
    s
}

/// Resamples a polyline so no segment is longer than `step` (original vertices kept).
pub fn densify(points: &[V2], step: f64) -> Vec<V2> {
    let mut out = Vec::with_capacity(points.len() * 2);
    for w in points.windows(2) {
        let d = w[1] - w[0];
        let n = (d.norm() / step).ceil().max(1.0) as usize;
        for k in 0..n {
            out.push(w[0] + d * (k as f64 / n as f64));
        }
    }
    if let Some(last) = points.last() {
        out.push(*last);
    }
    out
}

/// Unit tangent at vertex `i` (central difference; ends use their one segment).
pub fn tangent(points: &[V2], i: usize) -> V2 {
    let a = points[i.saturating_sub(1)];
    let b = points[(i + 1).min(points.len() - 1)];
    let d = b - a;
    let n = d.norm();
    if n < 1e-12 { V2::new(1.0, 0.0) } else { d / n }
}

/// The polyline offset sideways by `offset` metres (positive = left of travel), vertex by vertex.
pub fn offset(points: &[V2], offset: f64) -> Vec<V2> {
    (0..points.len())
        .map(|i| {
            let t = tangent(points, i);
            points[i] + V2::new(-t.y, t.x) * offset
        })
        .collect()
}

/// Point and unit tangent at arc length `s` (clamped to the polyline).
pub fn point_at(points: &[V2], s_table: &[f64], s: f64) -> (V2, V2) {
    let last = points.len() - 1;
    let s = s.clamp(0.0, s_table[last]);
    let i = match s_table.binary_search_by(|x| x.total_cmp(&s)) {
        Ok(i) => i.min(last.saturating_sub(1)),
        Err(i) => i.saturating_sub(1).min(last.saturating_sub(1)),
    };
    let seg = points[i + 1] - points[i];
    let len = s_table[i + 1] - s_table[i];
    let f = if len > 1e-12 {
        (s - s_table[i]) / len
    } else {
        0.0
    };
    let dir = if seg.norm() > 1e-12 {
        seg.normalize()
    } else {
        V2::new(1.0, 0.0)
    };
    (points[i] + seg * f, dir)
}

/// Distance from `p` to segment `a`–`b`.
#[inline]
pub fn seg_distance(p: V2, a: V2, b: V2) -> f64 {
    let ab = b - a;
    let l2 = ab.norm_squared();
    let t = if l2 > 0.0 {
        ((p - a).dot(&ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + ab * t - p).norm()
}

/// Distance from `p` to a polyline.
pub fn polyline_distance(p: V2, points: &[V2]) -> f64 {
    points
        .windows(2)
        .map(|w| seg_distance(p, w[0], w[1]))
        .fold(f64::INFINITY, f64::min)
}

/// Whether `p` lies inside the convex quadrilateral `q` (either winding).
#[inline]
pub fn in_convex_quad(p: [f64; 2], q: &[[f64; 2]; 4]) -> bool {
    let mut pos = false;
    let mut neg = false;
    for i in 0..4 {
        let a = q[i];
        let b = q[(i + 1) % 4];
        let c = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
        pos |= c > 0.0;
        neg |= c < 0.0;
    }
    !(pos && neg)
}

/// Whether `p` lies inside the simple polygon `poly` (even-odd rule).
pub fn in_polygon(p: V2, poly: &[V2]) -> bool {
    let mut inside = false;
    let n = poly.len();
    let mut j = n.wrapping_sub(1);
    for i in 0..n {
        let (a, b) = (poly[i], poly[j]);
        if (a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// Splits a polyline into the runs of vertices for which `keep` holds (runs of < 2 dropped).
pub fn split_where(points: &[V2], keep: impl Fn(V2) -> bool) -> Vec<Vec<V2>> {
    let mut out = Vec::new();
    let mut cur: Vec<V2> = Vec::new();
    for p in points {
        if keep(*p) {
            cur.push(*p);
        } else if !cur.is_empty() {
            if cur.len() >= 2 {
                out.push(std::mem::take(&mut cur));
            }
            cur.clear();
        }
    }
    if cur.len() >= 2 {
        out.push(cur);
    }
    out
}

/// Axis-aligned bounds (min, max) of a point set; `None` when empty.
pub fn bounds(points: impl IntoIterator<Item = V2>) -> Option<(V2, V2)> {
    let mut it = points.into_iter();
    let first = it.next()?;
    Some(it.fold((first, first), |(lo, hi), p| (lo.inf(&p), hi.sup(&p))))
}

/// A uniform bucket grid over bounding boxes (compressed rows): what lies near a point.
#[derive(Debug, Clone, Default)]
pub struct BucketIndex {
    origin: V2,
    cell: f64,
    cols: usize,
    rows: usize,
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl BucketIndex {
    /// Builds the index over `boxes` (item i covers `boxes[i]`), with square buckets of `cell` m.
    pub fn build(boxes: &[(V2, V2)], cell: f64) -> Self {
        let Some((lo, hi)) = bounds(boxes.iter().flat_map(|b| [b.0, b.1])) else {
            return Self::default();
        };
        let cols = (((hi.x - lo.x) / cell).floor() as usize + 1).min(1 << 14);
        let rows = (((hi.y - lo.y) / cell).floor() as usize + 1).min(1 << 14);
        let range = |b: &(V2, V2)| {
            let c0 = (((b.0.x - lo.x) / cell).floor().max(0.0) as usize).min(cols - 1);
            let c1 = (((b.1.x - lo.x) / cell).floor().max(0.0) as usize).min(cols - 1);
            let r0 = (((b.0.y - lo.y) / cell).floor().max(0.0) as usize).min(rows - 1);
            let r1 = (((b.1.y - lo.y) / cell).floor().max(0.0) as usize).min(rows - 1);
            (c0, c1, r0, r1)
        };
        let mut counts = vec![0u32; cols * rows + 1];
        for b in boxes {
            let (c0, c1, r0, r1) = range(b);
            for r in r0..=r1 {
                for c in c0..=c1 {
                    counts[r * cols + c + 1] += 1;
                }
            }
        }
        for i in 1..counts.len() {
            counts[i] += counts[i - 1];
        }
        let mut fill = counts.clone();
        let mut items = vec![0u32; counts[cols * rows] as usize];
        for (i, b) in boxes.iter().enumerate() {
            let (c0, c1, r0, r1) = range(b);
            for r in r0..=r1 {
                for c in c0..=c1 {
                    let k = r * cols + c;
                    items[fill[k] as usize] = i as u32;
                    fill[k] += 1;
                }
            }
        }
        Self {
            origin: lo,
            cell,
            cols,
            rows,
            starts: counts,
            items,
        }
    }

    /// The items whose box may contain (x, y).
    #[inline]
    pub fn query(&self, x: f64, y: f64) -> &[u32] {
        if self.cols == 0 {
            return &[];
        }
        let fx = (x - self.origin.x) / self.cell;
        let fy = (y - self.origin.y) / self.cell;
        if !(fx >= 0.0 && fy >= 0.0) {
            return &[];
        }
        let (c, r) = (fx as usize, fy as usize);
        if c >= self.cols || r >= self.rows {
            return &[];
        }
        let k = r * self.cols + c;
        &self.items[self.starts[k] as usize..self.starts[k + 1] as usize]
    }
}

/// Douglas–Peucker simplification: the vertices needed to stay within `tolerance` metres.
pub fn simplify(points: &[V2], tolerance: f64) -> Vec<V2> {
    if points.len() < 3 {
        return points.to_vec();
    }
    let mut keep = vec![false; points.len()];
    keep[0] = true;
    keep[points.len() - 1] = true;
    let mut stack = vec![(0usize, points.len() - 1)];
    while let Some((a, b)) = stack.pop() {
        let (mut far, mut dmax) = (a, 0.0);
        for i in a + 1..b {
            let d = seg_distance(points[i], points[a], points[b]);
            if d > dmax {
                dmax = d;
                far = i;
            }
        }
        if dmax > tolerance {
            keep[far] = true;
            stack.push((a, far));
            stack.push((far, b));
        }
    }
    points
        .iter()
        .zip(keep)
        .filter(|(_, k)| *k)
        .map(|(p, _)| *p)
        .collect()
}

/// `n` points evenly spaced by arc length along a polyline (closed: back to the start).
pub fn resample(points: &[[f64; 2]], closed: bool, n: usize) -> Vec<[f64; 2]> {
    let mut pts = points.to_vec();
    if closed && pts.len() > 1 {
        pts.push(pts[0]);
    }
    if pts.len() < 2 || n < 2 {
        return vec![pts.first().copied().unwrap_or([0.0, 0.0]); n.max(1)];
    }
    let seg = |a: [f64; 2], b: [f64; 2]| ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    let mut cum = vec![0.0];
    for w in pts.windows(2) {
        cum.push(cum[cum.len() - 1] + seg(w[0], w[1]));
    }
    let total = cum[cum.len() - 1];
    let mut out = Vec::with_capacity(n);
    let mut j = 0;
    for k in 0..n {
        let s = total * k as f64 / (n - 1) as f64;
        while j + 2 < cum.len() && cum[j + 1] < s {
            j += 1;
        }
        let len = cum[j + 1] - cum[j];
        let f = if len > 0.0 { (s - cum[j]) / len } else { 0.0 };
        let (a, b) = (pts[j], pts[j + 1]);
        out.push([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]);
    }
    out
}

/// Chamfer distance of two resampled point sets: ½ (mean nearest A→B + mean nearest B→A).
pub fn chamfer_distance(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    let one = |a: &[[f64; 2]], b: &[[f64; 2]]| -> f64 {
        a.iter()
            .map(|p| {
                b.iter()
                    .map(|q| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt())
                    .fold(f64::INFINITY, f64::min)
            })
            .sum::<f64>()
            / a.len().max(1) as f64
    };
    if a.is_empty() || b.is_empty() {
        return f64::INFINITY;
    }
    0.5 * (one(a, b) + one(b, a))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resampling_and_chamfer_by_hand() {
        let r = resample(&[[0.0, 0.0], [10.0, 0.0]], false, 11);
        assert_eq!(r.len(), 11);
        assert!((r[3][0] - 3.0).abs() < 1e-12);
        // A closed unit square resampled: first and last point coincide.
        let sq = resample(&[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]], true, 9);
        assert!((sq[2][0] - 1.0).abs() < 1e-12 && (sq[2][1] - 0.0).abs() < 1e-12);
        assert_eq!(sq[0], sq[8]);
        // Two parallel lines 0.5 m apart: Chamfer 0.5.
        let a = resample(&[[0.0, 0.0], [10.0, 0.0]], false, 100);
        let b = resample(&[[0.0, 0.5], [10.0, 0.5]], false, 100);
        assert!((chamfer_distance(&a, &b) - 0.5).abs() < 1e-9);
    }
}
