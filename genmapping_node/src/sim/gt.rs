//! Ground truth exactly as docs/DESIGN.md (Classes) rasterizes it: lines 5 cells thick, no
//! anti-aliasing, crossings as their closed outline, priority boundary > ped_crossing > divider.

use tiny_skia::{FillRule, LineCap, LineJoin, Mask, PathBuilder, Stroke, Transform};

use super::world::MapElement;
use crate::classes::ElementClass;
use crate::grid::BevGrid;

/// Line thickness of the ground truth, in cells (docs/DESIGN.md, Classes).
pub const GT_THICKNESS_CELLS: f32 = 5.0;

/// Rasterizes `elements` (in `base_link`, metres) into `grid`: one class id per cell, row-major,
/// row 0 at `y_min` (the grid layout), 0 where nothing is.
///
/// Every element is stroked `thickness_cells` wide with round caps and joins and no
/// anti-aliasing (a cell belongs to a line when its centre is covered); closed elements are
/// stroked as closed outlines. Classes are drawn lowest priority first so that boundary
/// overwrites ped_crossing, which overwrites divider.
pub fn rasterize_elements(
    elements: &[MapElement],
    grid: &BevGrid,
    thickness_cells: f32,
) -> Vec<u8> {
    let mut out = vec![0u8; grid.len()];
    let (Ok(w), Ok(h)) = (u32::try_from(grid.cols), u32::try_from(grid.rows)) else {
        return out;
    };
    let stroke = Stroke {
        width: thickness_cells,
        line_cap: LineCap::Round,
        line_join: LineJoin::Round,
        ..Stroke::default()
    };
    let res = grid.resolution;
    for class in ElementClass::BY_PRIORITY {
        let Some(mut mask) = Mask::new(w, h) else {
            return out;
        };
        let mut any = false;
        for e in elements
            .iter()
            .filter(|e| e.class == class && e.points.len() >= 2)
        {
            let mut pb = PathBuilder::new();
            for (i, p) in e.points.iter().enumerate() {
                // Pixel space: column edge 0 at x_min, so cell centres sit at i + 0.5.
                let px = ((p[0] - grid.x_min) / res) as f32;
                let py = ((p[1] - grid.y_min) / res) as f32;
                if i == 0 {
                    pb.move_to(px, py);
                } else {
                    pb.line_to(px, py);
                }
            }
            if e.closed {
                pb.close();
            }
            let Some(path) = pb.finish() else { continue };
            let Some(fill) = path.stroke(&stroke, 1.0) else {
                continue;
            };
            mask.fill_path(&fill, FillRule::Winding, false, Transform::identity());
            any = true;
        }
        if any {
            let id = class.id();
            for (o, m) in out.iter_mut().zip(mask.data()) {
                if *m > 0 {
                    *o = id;
                }
            }
        }
    }
    out
}

/// The elements seen from an ego pose: transformed into `base_link` (x forward, y left) and
/// clipped to `grid` enlarged by `margin` metres. Pieces keep their element's id; a closed
/// crossing that leaves the window becomes open pieces.
pub fn elements_in_base_link(
    elements: &[MapElement],
    pose: (f64, f64, f64),
    grid: &BevGrid,
    margin: f64,
) -> Vec<MapElement> {
    let (ex, ey, yaw) = pose;
    let (c, s) = (yaw.cos(), yaw.sin());
    let (x0, x1) = (grid.x_min - margin, grid.x_max() + margin);
    let (y0, y1) = (grid.y_min - margin, grid.y_max() + margin);
    let inside = |p: [f64; 2]| p[0] >= x0 && p[0] < x1 && p[1] >= y0 && p[1] < y1;
    let mut out = Vec::new();
    for e in elements {
        let mut pts: Vec<[f64; 2]> = e
            .points
            .iter()
            .map(|p| {
                let (dx, dy) = (p[0] - ex, p[1] - ey);
                [c * dx + s * dy, -s * dx + c * dy]
            })
            .collect();
        if pts.iter().all(|p| inside(*p)) {
            out.push(MapElement {
                points: pts,
                ..e.clone()
            });
            continue;
        }
        if e.closed
            && let Some(f) = pts.first().copied()
        {
            pts.push(f);
        }
        // Densify so that cutting at vertices follows the window edge closely.
        let dense = crate::geometry::polyline::densify(
            &pts.iter()
                .map(|p| nalgebra::Vector2::new(p[0], p[1]))
                .collect::<Vec<_>>(),
            0.25,
        );
        for piece in crate::geometry::polyline::split_where(&dense, |p| inside([p.x, p.y])) {
            out.push(MapElement {
                id: e.id,
                class: e.class,
                points: piece.iter().map(|p| [p.x, p.y]).collect(),
                closed: false,
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn el(id: u32, class: ElementClass, pts: &[[f64; 2]], closed: bool) -> MapElement {
        MapElement {
            id,
            class,
            points: pts.to_vec(),
            closed,
        }
    }

    #[test]
    fn a_line_is_five_cells_thick() {
        let g = BevGrid::default();
        let gt = rasterize_elements(
            &[el(
                1,
                ElementClass::Divider,
                &[[-10.0, 0.0], [10.0, 0.0]],
                false,
            )],
            &g,
            5.0,
        );
        let col = g.cols / 2;
        let thick = (0..g.rows).filter(|&r| gt[r * g.cols + col] == 1).count();
        assert_eq!(thick, 5);
    }
}
