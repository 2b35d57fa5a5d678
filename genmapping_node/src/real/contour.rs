//! Drivable-area outlines: a map-aligned mask (filled from polygons, or cropped from a map
//! raster) and its outline as closed polylines in `map` coordinates.
//!
//! The road boundary of the real datasets is the outline of a union of polygons (nuScenes:
//! road segments and lanes; Argoverse 2: drivable areas) or of a raster (nuScenes' semantic
//! prior). A union of overlapping polygons has no simple vector form, so both paths go through
//! a mask at 0.1 m and trace its outline: the union is the mask, its outline the boundary.

/// A boolean raster aligned with the `map` frame. Pixel (`col`, `row`) covers
/// x ∈ [x0 + col·res, x0 + (col + 1)·res), y ∈ [y0 + row·res, y0 + (row + 1)·res): row 0 is the
/// southern edge (the grid layout, unflipped).
#[derive(Debug, Clone, PartialEq)]
pub struct MapMask {
    /// West edge, metres.
    pub x0: f64,
    /// South edge, metres.
    pub y0: f64,
    /// Pixel size, metres.
    pub res: f64,
    /// Pixels along x.
    pub cols: usize,
    /// Pixels along y.
    pub rows: usize,
    /// Row-major, 1 inside, 0 outside.
    pub data: Vec<u8>,
}

impl MapMask {
    /// An empty mask of `cols × rows` pixels of `res` metres from (`x0`, `y0`).
    pub fn new(x0: f64, y0: f64, res: f64, cols: usize, rows: usize) -> Self {
        Self {
            x0,
            y0,
            res,
            cols,
            rows,
            data: vec![0; cols * rows],
        }
    }

    /// The mask around (`cx`, `cy`) reaching `radius` metres each way, at `res`.
    pub fn around(cx: f64, cy: f64, radius: f64, res: f64) -> Self {
        let n = ((2.0 * radius / res).ceil() as usize).max(1);
        Self::new(cx - radius, cy - radius, res, n, n)
    }

    /// Whether pixel (`col`, `row`) is inside; outside the mask is outside.
    pub fn get(&self, col: isize, row: isize) -> bool {
        if col < 0 || row < 0 || col as usize >= self.cols || row as usize >= self.rows {
            return false;
        }
        self.data[row as usize * self.cols + col as usize] != 0
    }

    /// Fills a polygon (exterior ring) minus its holes, even-odd per ring: a pixel is inside
    /// when its centre is inside the exterior and outside every hole.
    pub fn fill_polygon(&mut self, exterior: &[[f64; 2]], holes: &[Vec<[f64; 2]>]) {
        if exterior.len() < 3 {
            return;
        }
        let (mut ymin, mut ymax) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in exterior {
            ymin = ymin.min(p[1]);
            ymax = ymax.max(p[1]);
        }
        if !(ymin.is_finite() && ymax.is_finite()) {
            return;
        }
        let r0 = ((ymin - self.y0) / self.res - 0.5).floor().max(0.0) as usize;
        let r1 = (((ymax - self.y0) / self.res - 0.5).ceil().max(0.0) as usize).min(self.rows);
        let mut xs = Vec::new();
        for row in r0..r1 {
            let y = self.y0 + (row as f64 + 0.5) * self.res;
            // Crossings of the row's centre line with every ring: even-odd over all rings
            // is "inside the exterior and outside the holes" for a valid polygon.
            xs.clear();
            for ring in std::iter::once(exterior).chain(holes.iter().map(Vec::as_slice)) {
                crossings(ring, y, &mut xs);
            }
            xs.sort_by(f64::total_cmp);
            for pair in xs.chunks_exact(2) {
                let c0 = ((pair[0] - self.x0) / self.res - 0.5).ceil().max(0.0) as usize;
                let c1 = ((pair[1] - self.x0) / self.res - 0.5).floor();
                if c1 < 0.0 {
                    continue;
                }
                let c1 = (c1 as usize).min(self.cols.saturating_sub(1));
                if c0 <= c1 {
                    self.data[row * self.cols + c0..=row * self.cols + c1].fill(1);
                }
            }
        }
    }
}

/// x of every crossing of the closed `ring` with the horizontal line at `y` (half-open rule, so
/// a vertex on the line counts once).
fn crossings(ring: &[[f64; 2]], y: f64, out: &mut Vec<f64>) {
    let n = ring.len();
    for i in 0..n {
        let (a, b) = (ring[i], ring[(i + 1) % n]);
        if (a[1] <= y) != (b[1] <= y) {
            let t = (y - a[1]) / (b[1] - a[1]);
            out.push(a[0] + t * (b[0] - a[0]));
        }
    }
}

/// The outline of the mask's inside as closed loops in `map` coordinates (metres), traced
/// along pixel edges through edge midpoints (marching squares), then simplified to within
/// `tolerance` metres. The mask's own border counts as outside, so a region that reaches it is
/// closed along it; callers crop a margin beyond what they keep.
pub fn outline(mask: &MapMask, tolerance: f64) -> Vec<Vec<[f64; 2]>> {
    // Each square between four pixel centres yields up to two segments between the midpoints
    // of its sides (which lie on pixel edges); segments are linked into loops.
    let (w, h) = (mask.cols as isize, mask.rows as isize);
    // Segment endpoints as integer half-pixel coordinates (2·col, 2·row lattice of centres).
    let mut next: std::collections::HashMap<(i64, i64), Vec<(i64, i64)>> =
        std::collections::HashMap::new();
    let mut add = |a: (i64, i64), b: (i64, i64)| {
        next.entry(a).or_default().push(b);
    };
    for j in -1..h {
        for i in -1..w {
            // Square of pixel centres (i, j), (i+1, j), (i+1, j+1), (i, j+1).
            let bl = mask.get(i, j);
            let br = mask.get(i + 1, j);
            let tr = mask.get(i + 1, j + 1);
            let tl = mask.get(i, j + 1);
            let (x, y) = (2 * i as i64, 2 * j as i64);
            // Midpoints of the square's sides, in the doubled lattice.
            let bottom = (x + 1, y);
            let right = (x + 2, y + 1);
            let top = (x + 1, y + 2);
            let left = (x, y + 1);
            // Segments oriented with the inside on their left, so loops run counter-clockwise
            // around regions and clockwise around holes.
            match (bl, br, tr, tl) {
                (false, false, false, false) | (true, true, true, true) => {}
                (true, false, false, false) => add(bottom, left),
                (false, true, false, false) => add(right, bottom),
                (false, false, true, false) => add(top, right),
                (false, false, false, true) => add(left, top),
                (true, true, false, false) => add(right, left),
                (false, true, true, false) => add(top, bottom),
                (false, false, true, true) => add(left, right),
                (true, false, false, true) => add(bottom, top),
                (true, true, true, false) => add(top, left),
                (true, true, false, true) => add(right, top),
                (true, false, true, true) => add(bottom, right),
                (false, true, true, true) => add(left, bottom),
                // Saddles: the two inside corners stay apart (4-connected inside).
                (true, false, true, false) => {
                    add(bottom, left);
                    add(top, right);
                }
                (false, true, false, true) => {
                    add(right, bottom);
                    add(left, top);
                }
            }
        }
    }
    let mut loops = Vec::new();
    // Sorted, so the same mask always gives the same loops starting at the same points.
    let mut starts: Vec<(i64, i64)> = next.keys().copied().collect();
    starts.sort_unstable();
    for s in starts {
        while let Some(first) = next.get_mut(&s).and_then(Vec::pop) {
            let mut ring = vec![s];
            let mut cur = first;
            while cur != s {
                ring.push(cur);
                match next.get_mut(&cur).and_then(Vec::pop) {
                    Some(n) => cur = n,
                    None => break,
                }
            }
            if ring.len() >= 3 {
                let pts: Vec<[f64; 2]> = ring
                    .iter()
                    .map(|&(x, y)| {
                        [
                            mask.x0 + (x as f64 / 2.0 + 0.5) * mask.res,
                            mask.y0 + (y as f64 / 2.0 + 0.5) * mask.res,
                        ]
                    })
                    .collect();
                loops.push(simplify_closed(&pts, tolerance));
            }
        }
    }
    loops
}

/// Douglas–Peucker on a closed ring, split at its first point and the point farthest from it.
fn simplify_closed(pts: &[[f64; 2]], tolerance: f64) -> Vec<[f64; 2]> {
    if pts.len() < 4 || tolerance <= 0.0 {
        return pts.to_vec();
    }
    let d2 = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
    let far = (1..pts.len())
        .max_by(|&a, &b| d2(pts[0], pts[a]).total_cmp(&d2(pts[0], pts[b])))
        .unwrap_or(pts.len() / 2);
    let mut a: Vec<[f64; 2]> = pts[..=far].to_vec();
    let mut b: Vec<[f64; 2]> = pts[far..].to_vec();
    b.push(pts[0]);
    a = douglas_peucker(&a, tolerance);
    b = douglas_peucker(&b, tolerance);
    a.pop();
    b.pop();
    a.extend(b);
    a
}

/// Douglas–Peucker simplification of an open polyline (end points kept).
fn douglas_peucker(pts: &[[f64; 2]], tol: f64) -> Vec<[f64; 2]> {
    if pts.len() < 3 {
        return pts.to_vec();
    }
    let mut keep = vec![false; pts.len()];
    keep[0] = true;
    keep[pts.len() - 1] = true;
    let mut stack = vec![(0usize, pts.len() - 1)];
    while let Some((s, e)) = stack.pop() {
        let (a, b) = (pts[s], pts[e]);
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len = dx.hypot(dy);
        let mut best = (0.0, 0usize);
        for (k, p) in pts.iter().enumerate().take(e).skip(s + 1) {
            let d = if len > 0.0 {
                ((p[0] - a[0]) * dy - (p[1] - a[1]) * dx).abs() / len
            } else {
                (p[0] - a[0]).hypot(p[1] - a[1])
            };
            if d > best.0 {
                best = (d, k);
            }
        }
        if best.0 > tol {
            keep[best.1] = true;
            stack.push((s, best.1));
            stack.push((best.1, e));
        }
    }
    pts.iter()
        .zip(keep)
        .filter(|(_, k)| *k)
        .map(|(p, _)| *p)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn area(ring: &[[f64; 2]]) -> f64 {
        let n = ring.len();
        (0..n)
            .map(|i| {
                let (a, b) = (ring[i], ring[(i + 1) % n]);
                a[0] * b[1] - b[0] * a[1]
            })
            .sum::<f64>()
            / 2.0
    }

    #[test]
    fn a_filled_square_has_one_counter_clockwise_outline_on_its_edges() {
        let mut m = MapMask::new(0.0, 0.0, 0.1, 100, 100);
        m.fill_polygon(&[[2.0, 3.0], [6.0, 3.0], [6.0, 7.0], [2.0, 7.0]], &[]);
        // Pixel centres inside [2, 6] × [3, 7]: 40 × 40 of them.
        assert_eq!(m.data.iter().filter(|&&v| v == 1).count(), 1600);
        let loops = outline(&m, 0.01);
        assert_eq!(loops.len(), 1);
        let ring = &loops[0];
        // Traced through edge midpoints: the outline lies on the pixel edges 2.0, 6.0, 3.0, 7.0
        // cut at the corners (4 straight sides, 4 corner bevels).
        assert!(area(ring) > 0.0, "counter-clockwise");
        assert!((area(ring) - 16.0).abs() < 0.05, "area {}", area(ring));
        for p in ring {
            let on_x = (p[0] - 2.0).abs() < 0.051 || (p[0] - 6.0).abs() < 0.051;
            let on_y = (p[1] - 3.0).abs() < 0.051 || (p[1] - 7.0).abs() < 0.051;
            assert!(on_x || on_y, "{p:?} off the square's sides");
        }
        // Four sides and four corner bevels, plus at most the ring's start on a side.
        assert!(
            ring.len() <= 9,
            "simplified to the sides: {} points",
            ring.len()
        );
    }

    #[test]
    fn holes_stay_empty_and_get_their_own_clockwise_loop() {
        let mut m = MapMask::new(0.0, 0.0, 0.1, 100, 100);
        let hole = vec![[4.0, 4.0], [6.0, 4.0], [6.0, 6.0], [4.0, 6.0]];
        m.fill_polygon(&[[1.0, 1.0], [9.0, 1.0], [9.0, 9.0], [1.0, 9.0]], &[hole]);
        assert!(!m.get(50, 50), "the hole's centre is outside");
        assert!(m.get(20, 20));
        let loops = outline(&m, 0.01);
        assert_eq!(loops.len(), 2);
        let mut areas: Vec<f64> = loops.iter().map(|l| area(l)).collect();
        areas.sort_by(f64::total_cmp);
        assert!((areas[0] + 4.0).abs() < 0.05, "hole loop {areas:?}");
        assert!((areas[1] - 64.0).abs() < 0.1, "outer loop {areas:?}");
    }

    #[test]
    fn overlapping_polygons_make_one_outline_of_their_union() {
        let mut m = MapMask::new(0.0, 0.0, 0.1, 100, 60);
        m.fill_polygon(&[[1.0, 1.0], [5.0, 1.0], [5.0, 5.0], [1.0, 5.0]], &[]);
        m.fill_polygon(&[[4.0, 2.0], [8.0, 2.0], [8.0, 4.0], [4.0, 4.0]], &[]);
        let loops = outline(&m, 0.01);
        assert_eq!(loops.len(), 1);
        assert!((area(&loops[0]) - (16.0 + 6.0)).abs() < 0.1);
    }

    #[test]
    fn a_region_cut_by_the_mask_border_is_closed_along_it() {
        let mut m = MapMask::new(0.0, 0.0, 0.1, 50, 50);
        m.fill_polygon(&[[-1.0, 1.0], [3.0, 1.0], [3.0, 3.0], [-1.0, 3.0]], &[]);
        let loops = outline(&m, 0.01);
        assert_eq!(loops.len(), 1);
        let west = loops[0].iter().map(|p| p[0]).fold(f64::INFINITY, f64::min);
        assert!(
            west.abs() < 1e-9,
            "closed along the mask's west edge: {west}"
        );
    }
}
