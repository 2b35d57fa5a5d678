//! Semantic grid → vector map: per class, instances (morphological close, connected
//! components, small ones dropped) → ordered polylines (the skeleton traced end to end;
//! crossings as closed outlines) → simplified → metres in `base_link`, each with a confidence.

use crate::classes::ElementClass;
use std::collections::VecDeque;

use crate::geometry::polyline::{V2, simplify};
use crate::grid::BevGrid;

/// Settings of the vectorizer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VectorizeConfig {
    /// Iterations of 3×3 dilation then erosion that close gaps (dashes, noise) before grouping.
    pub close_iterations: usize,
    /// Components with fewer cells are dropped as noise.
    pub min_cells: usize,
    /// Polylines shorter than this (metres) are dropped.
    pub min_length_m: f64,
    /// Douglas–Peucker tolerance, metres.
    pub simplify_m: f64,
}

impl Default for VectorizeConfig {
    fn default() -> Self {
        Self {
            close_iterations: 2,
            min_cells: 20,
            min_length_m: 1.0,
            simplify_m: 0.15,
        }
    }
}

/// One vectorized map element in `base_link`.
#[derive(Debug, Clone, PartialEq)]
pub struct VectorElement {
    /// The element's class.
    pub class: ElementClass,
    /// Vertices in metres (x forward, y left).
    pub points: Vec<[f64; 2]>,
    /// Whether the outline closes (crossings).
    pub closed: bool,
    /// Mean class probability over the instance's cells (1 for a hard class map).
    pub confidence: f32,
}

/// Vectorizes a class map (`classes[cell]` ∈ 0..=3, grid layout) with optional per-class
/// probabilities (`probs[c - 1]` of shape [rows, cols] for classes 1..=3) for the confidences.
pub fn vectorize(
    classes: &[u8],
    probs: Option<&[Vec<f32>; 3]>,
    grid: &BevGrid,
    config: &VectorizeConfig,
) -> Vec<VectorElement> {
    let (rows, cols) = (grid.rows, grid.cols);
    if classes.len() != rows * cols {
        return Vec::new();
    }
    let mut out = Vec::new();
    for class in ElementClass::BY_PRIORITY {
        let id = class.id();
        let mut mask: Vec<bool> = classes.iter().map(|&c| c == id).collect();
        for _ in 0..config.close_iterations {
            mask = dilate(&mask, rows, cols);
        }
        for _ in 0..config.close_iterations {
            mask = erode(&mask, rows, cols);
        }
        for component in components(&mask, rows, cols) {
            if component.len() < config.min_cells {
                continue;
            }
            let confidence = match probs {
                Some(p) => {
                    let p = &p[class.index()];
                    // f64: thousands of cells summed in f32 drift in the sixth digit.
                    let sum: f64 = component
                        .iter()
                        .map(|&i| f64::from(p.get(i).copied().unwrap_or(0.0)))
                        .sum();
                    (sum / component.len() as f64) as f32
                }
                None => 1.0,
            };
            let to_m = |i: usize| {
                let (x, y) = grid.cell_center(i / cols, i % cols);
                V2::new(x, y)
            };
            let polylines: Vec<(Vec<V2>, bool)> = if class == ElementClass::PedCrossing {
                vec![(
                    convex_hull(component.iter().map(|&i| to_m(i)).collect()),
                    true,
                )]
            } else {
                skeleton_paths(
                    &component,
                    rows,
                    cols,
                    config.min_length_m / grid.resolution,
                )
                .into_iter()
                .map(|path| (path.into_iter().map(to_m).collect(), false))
                .collect()
            };
            for (pts, closed) in polylines {
                let pts = simplify(&pts, config.simplify_m);
                let length: f64 = pts.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
                if pts.len() < 2 || (!closed && length < config.min_length_m) {
                    continue;
                }
                out.push(VectorElement {
                    class,
                    points: pts.iter().map(|p| [p.x, p.y]).collect(),
                    closed,
                    confidence,
                });
            }
        }
    }
    out
}

const NEIGHBOURS: [(isize, isize); 8] = [
    (-1, -1),
    (-1, 0),
    (-1, 1),
    (0, -1),
    (0, 1),
    (1, -1),
    (1, 0),
    (1, 1),
];

fn neighbours(i: usize, rows: usize, cols: usize) -> impl Iterator<Item = usize> {
    let (r, c) = ((i / cols) as isize, (i % cols) as isize);
    NEIGHBOURS.iter().filter_map(move |&(dr, dc)| {
        let (rr, cc) = (r + dr, c + dc);
        (rr >= 0 && cc >= 0 && (rr as usize) < rows && (cc as usize) < cols)
            .then(|| rr as usize * cols + cc as usize)
    })
}

fn dilate(m: &[bool], rows: usize, cols: usize) -> Vec<bool> {
    (0..m.len())
        .map(|i| m[i] || neighbours(i, rows, cols).any(|j| m[j]))
        .collect()
}

fn erode(m: &[bool], rows: usize, cols: usize) -> Vec<bool> {
    // Cells on the grid border keep their value: the map continues beyond it.
    (0..m.len())
        .map(|i| m[i] && neighbours(i, rows, cols).all(|j| m[j]))
        .collect()
}

/// 8-connected components, each a list of cell indices.
fn components(m: &[bool], rows: usize, cols: usize) -> Vec<Vec<usize>> {
    let mut seen = vec![false; m.len()];
    let mut out = Vec::new();
    for start in 0..m.len() {
        if !m[start] || seen[start] {
            continue;
        }
        let mut comp = Vec::new();
        let mut queue = VecDeque::from([start]);
        seen[start] = true;
        while let Some(i) = queue.pop_front() {
            comp.push(i);
            for j in neighbours(i, rows, cols) {
                if m[j] && !seen[j] {
                    seen[j] = true;
                    queue.push_back(j);
                }
            }
        }
        out.push(comp);
    }
    out
}

/// Zhang–Suen thinning of one component (cell indices) to a one-cell-wide skeleton.
fn thin(component: &[usize], rows: usize, cols: usize) -> Vec<bool> {
    let mut m = vec![false; rows * cols];
    for &i in component {
        m[i] = true;
    }
    let at = |m: &[bool], r: isize, c: isize| -> bool {
        r >= 0
            && c >= 0
            && (r as usize) < rows
            && (c as usize) < cols
            && m[r as usize * cols + c as usize]
    };
    loop {
        let mut changed = false;
        for step in 0..2 {
            let mut remove = Vec::new();
            for &i in component {
                if !m[i] {
                    continue;
                }
                let (r, c) = ((i / cols) as isize, (i % cols) as isize);
                // P2..P9 clockwise from north.
                let p = [
                    at(&m, r - 1, c),
                    at(&m, r - 1, c + 1),
                    at(&m, r, c + 1),
                    at(&m, r + 1, c + 1),
                    at(&m, r + 1, c),
                    at(&m, r + 1, c - 1),
                    at(&m, r, c - 1),
                    at(&m, r - 1, c - 1),
                ];
                let b = p.iter().filter(|&&v| v).count();
                let a = (0..8).filter(|&k| !p[k] && p[(k + 1) % 8]).count();
                let (p2, p4, p6, p8) = (p[0], p[2], p[4], p[6]);
                // Zhang–Suen: step 1 needs P2·P4·P6 = 0 and P4·P6·P8 = 0, step 2 needs
                // P2·P4·P8 = 0 and P2·P6·P8 = 0; written factored.
                let cond = if step == 0 {
                    !(p4 && p6 && (p2 || p8))
                } else {
                    !(p2 && p8 && (p4 || p6))
                };
                if (2..=6).contains(&b) && a == 1 && cond {
                    remove.push(i);
                }
            }
            changed |= !remove.is_empty();
            for i in remove {
                m[i] = false;
            }
        }
        if !changed {
            return m;
        }
    }
}

/// Breadth-first distances from `start` over skeleton cells; returns (farthest cell, parents).
fn bfs(skel: &[bool], start: usize, rows: usize, cols: usize) -> (usize, Vec<usize>) {
    let mut parent = vec![usize::MAX; skel.len()];
    parent[start] = start;
    let mut queue = VecDeque::from([start]);
    let mut last = start;
    while let Some(i) = queue.pop_front() {
        last = i;
        for j in neighbours(i, rows, cols) {
            if skel[j] && parent[j] == usize::MAX {
                parent[j] = i;
                queue.push_back(j);
            }
        }
    }
    (last, parent)
}

/// The skeleton's longest paths, end to end: the diameter first, then what is left of at
/// least `min_cells` length (a boundary that branches gives several polylines).
fn skeleton_paths(
    component: &[usize],
    rows: usize,
    cols: usize,
    min_cells: f64,
) -> Vec<Vec<usize>> {
    let mut skel = thin(component, rows, cols);
    let mut out = Vec::new();
    while let Some(&start) = component.iter().find(|&&i| skel[i]) {
        // Farthest from anywhere is an end; farthest from that end is the other end.
        let (a, _) = bfs(&skel, start, rows, cols);
        let (b, parent) = bfs(&skel, a, rows, cols);
        let mut path = vec![b];
        let mut cur = b;
        while cur != a {
            cur = parent[cur];
            path.push(cur);
        }
        // Remove the path and the cells touching it, so side branches start fresh.
        let reached: Vec<usize> = component
            .iter()
            .copied()
            .filter(|&i| skel[i] && parent[i] != usize::MAX)
            .collect();
        for &i in &path {
            skel[i] = false;
        }
        if path.len() as f64 >= min_cells {
            out.push(path);
        }
        // Branches of this piece shorter than a polyline are noise: drop the piece's leftovers
        // unless they are long enough to be traced on the next round.
        let leftover: usize = reached.iter().filter(|&&i| skel[i]).count();
        if (leftover as f64) < min_cells {
            for i in reached {
                skel[i] = false;
            }
        }
    }
    out
}

/// Convex hull (monotone chain), counter-clockwise, not repeating the first point.
fn convex_hull(mut pts: Vec<V2>) -> Vec<V2> {
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: V2, a: V2, b: V2| (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
    let half = |points: &mut dyn Iterator<Item = &V2>| {
        let mut h: Vec<V2> = Vec::new();
        for &p in points {
            while h.len() >= 2 && cross(h[h.len() - 2], h[h.len() - 1], p) <= 0.0 {
                h.pop();
            }
            h.push(p);
        }
        h.pop();
        h
    };
    let mut hull = half(&mut pts.iter());
    hull.extend(half(&mut pts.iter().rev()));
    hull
}

#[cfg(test)]
mod tests;
