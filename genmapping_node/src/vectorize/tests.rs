use super::*;
use crate::classes::ElementClass;
use crate::sim::{MapElement, rasterize_elements};

fn element(id: u32, class: ElementClass, points: &[[f64; 2]], closed: bool) -> MapElement {
    MapElement {
        id,
        class,
        points: points.to_vec(),
        closed,
    }
}

/// Mean distance from each densified point of `a` to the polyline `b` (metres).
fn one_way(a: &[[f64; 2]], b: &[[f64; 2]], closed: bool) -> f64 {
    let to = |p: &[[f64; 2]]| -> Vec<V2> {
        let mut v: Vec<V2> = p.iter().map(|q| V2::new(q[0], q[1])).collect();
        if closed && !v.is_empty() {
            v.push(v[0]);
        }
        v
    };
    let (a, b) = (to(a), to(b));
    let dense = crate::geometry::polyline::densify(&a, 0.1);
    dense
        .iter()
        .map(|&p| crate::geometry::polyline::polyline_distance(p, &b))
        .sum::<f64>()
        / dense.len() as f64
}

fn chamfer(a: &[[f64; 2]], b: &[[f64; 2]], closed: bool) -> f64 {
    0.5 * (one_way(a, b, closed) + one_way(b, a, closed))
}

#[test]
fn straight_and_curved_lines_come_back_as_ordered_polylines() {
    let grid = BevGrid::default();
    let curve: Vec<[f64; 2]> = (0..=40)
        .map(|k| {
            let x = -20.0 + k as f64;
            [x, -8.0 + 0.01 * x * x]
        })
        .collect();
    let gt = vec![
        element(
            1,
            ElementClass::Divider,
            &[[-25.0, 1.75], [25.0, 1.75]],
            false,
        ),
        element(2, ElementClass::Boundary, &curve, false),
    ];
    let classes = rasterize_elements(&gt, &grid, 5.0);
    let out = vectorize(&classes, None, &grid, &VectorizeConfig::default());
    let dividers: Vec<_> = out
        .iter()
        .filter(|e| e.class == ElementClass::Divider)
        .collect();
    let boundaries: Vec<_> = out
        .iter()
        .filter(|e| e.class == ElementClass::Boundary)
        .collect();
    assert_eq!(dividers.len(), 1, "{out:?}");
    assert_eq!(boundaries.len(), 1, "{out:?}");
    let d = chamfer(&dividers[0].points, &gt[0].points, false);
    let b = chamfer(&boundaries[0].points, &gt[1].points, false);
    assert!(d < 0.3, "divider chamfer {d}");
    assert!(b < 0.3, "boundary chamfer {b}");
    // Traced end to end: the straight divider needs only its two ends.
    assert!(dividers[0].points.len() <= 4, "{:?}", dividers[0].points);
    let xs: Vec<f64> = dividers[0].points.iter().map(|p| p[0]).collect();
    assert!(xs.windows(2).all(|w| w[1] > w[0]) || xs.windows(2).all(|w| w[1] < w[0]));
    assert!(!dividers[0].closed && dividers[0].confidence == 1.0);
}

#[test]
fn crossings_become_closed_outlines() {
    let grid = BevGrid::default();
    let rect = [[10.0, -6.0], [13.0, -6.0], [13.0, 6.0], [10.0, 6.0]];
    let gt = vec![element(7, ElementClass::PedCrossing, &rect, true)];
    let classes = rasterize_elements(&gt, &grid, 5.0);
    let out = vectorize(&classes, None, &grid, &VectorizeConfig::default());
    assert_eq!(out.len(), 1, "{out:?}");
    assert!(out[0].closed && out[0].class == ElementClass::PedCrossing);
    let c = chamfer(&out[0].points, &rect, true);
    // The hull runs along the outside of the 5-cell stroke: within its half width.
    assert!(c < 0.45, "crossing chamfer {c}");
}

#[test]
fn separate_instances_and_noise() {
    let grid = BevGrid::default();
    let gt = vec![
        element(
            1,
            ElementClass::Divider,
            &[[-25.0, -5.0], [25.0, -5.0]],
            false,
        ),
        element(
            2,
            ElementClass::Divider,
            &[[-25.0, 5.0], [25.0, 5.0]],
            false,
        ),
    ];
    let mut classes = rasterize_elements(&gt, &grid, 5.0);
    // A few isolated noise cells.
    for &(r, c) in &[(10, 10), (150, 300), (190, 20)] {
        classes[r * grid.cols + c] = 1;
    }
    let out = vectorize(&classes, None, &grid, &VectorizeConfig::default());
    assert_eq!(out.len(), 2, "{out:?}");
    let mut ys: Vec<f64> = out.iter().map(|e| e.points[0][1]).collect();
    ys.sort_by(f64::total_cmp);
    assert!(
        (ys[0] + 5.0).abs() < 0.3 && (ys[1] - 5.0).abs() < 0.3,
        "{ys:?}"
    );
}

#[test]
fn dashed_predictions_are_closed_into_one_line_and_confidence_is_the_mean() {
    let grid = BevGrid::default();
    let full = rasterize_elements(
        &[element(
            1,
            ElementClass::Divider,
            &[[-25.0, 0.0], [25.0, 0.0]],
            false,
        )],
        &grid,
        5.0,
    );
    // Knock out 2-cell gaps every 20 cells, as a model may on dashed paint.
    let mut classes = full.clone();
    for r in 0..grid.rows {
        for c in 0..grid.cols {
            if c % 20 < 2 {
                classes[r * grid.cols + c] = 0;
            }
        }
    }
    let p = [
        vec![0.8f32; grid.len()],
        vec![0.0; grid.len()],
        vec![0.0; grid.len()],
    ];
    let out = vectorize(&classes, Some(&p), &grid, &VectorizeConfig::default());
    assert_eq!(out.len(), 1, "{out:?}");
    assert!((out[0].confidence - 0.8).abs() < 1e-6);
    let len: f64 = out[0]
        .points
        .windows(2)
        .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
        .sum();
    assert!(len > 45.0, "length {len}");
    assert!(vectorize(&classes[1..], None, &grid, &VectorizeConfig::default()).is_empty());
}
