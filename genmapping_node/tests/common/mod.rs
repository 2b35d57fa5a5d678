//! Helpers shared by the converter tests (`nuscenes.rs`, `argoverse2.rs`, `openlane.rs`) and
//! the ground-truth tests (`sim_gt.rs`).

use std::path::Path;

use genmapping::grid::BevGrid;

pub mod python;

/// Asserts that a failed conversion left nothing at any of `outputs`, nor at their
/// `.partial` siblings (where the converters write until they finish).
pub fn assert_nothing_left(outputs: &[&Path], context: &str) {
    for p in outputs {
        let partial = genmapping::real::writer::partial_of(p);
        for q in [*p, partial.as_path()] {
            assert!(!q.exists(), "{} left behind ({context})", q.display());
        }
    }
}

/// Per cell, whether the drivable plane `d` changes between it and its right or lower
/// neighbour (the edge is marked on the cell left of or above it).
pub fn drivable_edges(g: &BevGrid, d: &[u8]) -> Vec<bool> {
    (0..g.len())
        .map(|i| {
            let (r, c) = (i / g.cols, i % g.cols);
            (c + 1 < g.cols && d[i + 1] != d[i]) || (r + 1 < g.rows && d[i + g.cols] != d[i])
        })
        .collect()
}

/// Share of the cells in `from` that have a cell of `to` within `radius` cells (1 when `from`
/// has none).
pub fn share_near(g: &BevGrid, from: &[bool], to: &[bool], radius: i64) -> f64 {
    let (mut n, mut near) = (0usize, 0usize);
    for r in 0..g.rows as i64 {
        for c in 0..g.cols as i64 {
            if !from[(r * g.cols as i64 + c) as usize] {
                continue;
            }
            n += 1;
            let hit = (-radius..=radius).any(|dr| {
                (-radius..=radius).any(|dc| {
                    let (rr, cc) = (r + dr, c + dc);
                    rr >= 0
                        && cc >= 0
                        && rr < g.rows as i64
                        && cc < g.cols as i64
                        && to[(rr * g.cols as i64 + cc) as usize]
                })
            });
            near += usize::from(hit);
        }
    }
    if n == 0 { 1.0 } else { near as f64 / n as f64 }
}
