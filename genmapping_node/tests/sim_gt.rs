//! The ground truth rasterizer follows docs/DESIGN.md (Classes): continuous dividers, crossing
//! outlines, boundary > ped_crossing > divider, 5 cells thick.

use crate::common;

use genmapping::classes::ElementClass;
use genmapping::grid::BevGrid;
use genmapping::sim::{MapElement, procedural, rasterize_elements};

fn el(id: u32, class: ElementClass, pts: &[[f64; 2]], closed: bool) -> MapElement {
    MapElement {
        id,
        class,
        points: pts.to_vec(),
        closed,
    }
}

fn at(g: &BevGrid, gt: &[u8], x: f64, y: f64) -> u8 {
    let c = ((x - g.x_min) / g.resolution).floor() as usize;
    let r = ((y - g.y_min) / g.resolution).floor() as usize;
    gt[r * g.cols + c]
}

#[test]
fn dashed_divider_is_continuous_in_ground_truth() {
    // A procedural world's dividers are single polylines even where the paint is dashed: every
    // cell along a divider's centre, gaps included, is class 1 (or a higher-priority class).
    let g = BevGrid::default();
    let world = procedural::generate(21, 80.0);
    let s = genmapping::sim::Simulator::new(
        world,
        &genmapping::geometry::Rig {
            name: "none".into(),
            source: String::new(),
            cameras: vec![],
        },
        g,
        0.5,
        21,
        None,
    );
    let (gt, els) = s.ground_truth(0);
    let p = s.pose(0);
    let (mut checked, mut unpainted) = (0, 0);
    for e in els.iter().filter(|e| e.class == ElementClass::Divider) {
        for w in e.points.windows(2) {
            for k in 0..10 {
                let f = k as f64 / 10.0;
                let (x, y) = (
                    w[0][0] + (w[1][0] - w[0][0]) * f,
                    w[0][1] + (w[1][1] - w[0][1]) * f,
                );
                if x > g.x_min + 0.5
                    && x < g.x_max() - 0.5
                    && y > g.y_min + 0.5
                    && y < g.y_max() - 0.5
                {
                    assert!(
                        at(&g, &gt, x, y) >= 1,
                        "gap in divider {} at ({x:.2}, {y:.2})",
                        e.id
                    );
                    checked += 1;
                    let wx = p.x + x * p.yaw.cos() - y * p.yaw.sin();
                    let wy = p.y + x * p.yaw.sin() + y * p.yaw.cos();
                    if s.world().paint_at(wx, wy).is_none() {
                        unpainted += 1;
                    }
                }
            }
        }
    }
    assert!(checked > 500, "only {checked} divider samples in view");
    // Some of those samples fall in the gaps of dashed paint: the GT bridges them.
    assert!(unpainted > 50, "only {unpainted} samples in paint gaps");
}

#[test]
fn crossing_is_an_outline() {
    let g = BevGrid::default();
    let quad = [[5.0, -4.0], [9.0, -4.0], [9.0, 4.0], [5.0, 4.0]];
    let gt = rasterize_elements(&[el(1, ElementClass::PedCrossing, &quad, true)], &g, 5.0);
    assert_eq!(at(&g, &gt, 7.0, 0.0), 0, "interior is background");
    for (x, y) in [(5.0, 0.0), (9.0, 0.0), (7.0, -4.0), (7.0, 4.0)] {
        assert_eq!(at(&g, &gt, x, y), 2, "edge at ({x}, {y})");
    }
    // Closed: the closing edge (5,4)→(5,−4) is drawn too.
    assert_eq!(at(&g, &gt, 5.0, -2.0), 2);
}

#[test]
fn overlap_priority_is_boundary_then_crossing_then_divider() {
    let g = BevGrid::default();
    let els = [
        el(
            3,
            ElementClass::Boundary,
            &[[0.0, -10.0], [0.0, 10.0]],
            false,
        ),
        el(
            1,
            ElementClass::Divider,
            &[[-10.0, 0.0], [10.0, 0.0]],
            false,
        ),
        el(
            2,
            ElementClass::PedCrossing,
            &[[-10.0, 2.0], [10.0, 2.0]],
            false,
        ),
        el(
            4,
            ElementClass::Divider,
            &[[5.0, -10.0], [5.0, 10.0]],
            false,
        ),
    ];
    let gt = rasterize_elements(&els, &g, 5.0);
    assert_eq!(at(&g, &gt, 0.0, 0.0), 3, "boundary over divider");
    assert_eq!(at(&g, &gt, 0.0, 2.0), 3, "boundary over crossing");
    assert_eq!(at(&g, &gt, 5.0, 2.0), 2, "crossing over divider");
    assert_eq!(at(&g, &gt, -5.0, 0.0), 1);
    // Order of the input does not matter.
    let mut rev = els.to_vec();
    rev.reverse();
    assert_eq!(rasterize_elements(&rev, &g, 5.0), gt);
}

#[test]
fn lines_are_five_cells_thick_and_unflipped() {
    let g = BevGrid::default();
    let gt = rasterize_elements(
        &[el(
            1,
            ElementClass::Boundary,
            &[[-20.0, 7.5], [20.0, 7.5]],
            false,
        )],
        &g,
        5.0,
    );
    let col = 200;
    let rows: Vec<usize> = (0..g.rows).filter(|&r| gt[r * g.cols + col] == 3).collect();
    assert_eq!(rows.len(), 5);
    // y = +7.5 m is row 150 (row 0 at y = −15): the PNG layout is not flipped.
    assert!(rows.contains(&150), "{rows:?}");
}

#[test]
fn the_drivable_plane_is_the_road_surface_and_its_outline_is_the_boundary() {
    let g = BevGrid::default();
    let no_cameras = genmapping::geometry::Rig {
        name: "none".into(),
        source: String::new(),
        cameras: vec![],
    };
    let all = procedural::Variety {
        islands: true,
        oblique: true,
        lots: true,
        wide: true,
    };
    let map = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../params/osm/lanelet2_karlsruhe_mapping_example.osm");
    let mut worlds: Vec<(String, genmapping::sim::World)> = Vec::new();
    for seed in [3, 8, 21] {
        worlds.push((format!("plain {seed}"), procedural::generate(seed, 120.0)));
        worlds.push((
            format!("varied {seed}"),
            procedural::generate_with(seed, 120.0, all),
        ));
    }
    worlds.push((
        "karlsruhe".into(),
        genmapping::sim::lanelet2::load_world(&map, 1).unwrap(),
    ));
    for (name, world) in worlds {
        let s = genmapping::sim::Simulator::new(world, &no_cameras, g, 0.5, 5, None);
        for frame in [0, 6] {
            let d = s.drivable(frame);
            assert_eq!(d.len(), g.len());
            assert!(d.iter().all(|&v| v <= 1), "{name}: values 0 and 1 only");
            // The ego stands on the road, and the cells agree with the world's surface.
            let p = s.pose(frame);
            assert_eq!(
                at(&g, &d, 0.1, 0.1),
                1,
                "{name} frame {frame}: ego off the road"
            );
            let (sn, cs) = p.yaw.sin_cos();
            for (x, y) in [(12.0, 4.0), (-20.0, -9.0), (25.0, 13.5)] {
                let (wx, wy) = (p.x + cs * x - sn * y, p.y + sn * x + cs * y);
                let road = s.world().surface_at(wx, wy) == genmapping::sim::world::Surface::Road;
                // The sample points are not cell centres: skip those within a cell of an edge.
                let c = ((x - g.x_min) / g.resolution) as usize;
                let r = ((y - g.y_min) / g.resolution) as usize;
                let cell = d[r * g.cols + c];
                let around = [(0, 1), (1, 0), (0, -1), (-1, 0)].iter().all(|(dr, dc)| {
                    d[(r as i64 + dr) as usize * g.cols + (c as i64 + dc) as usize] == cell
                });
                if around {
                    assert_eq!(cell == 1, road, "{name} frame {frame} at ({x}, {y})");
                }
            }
            let (gt, _) = s.ground_truth(frame);
            let boundary: Vec<bool> = gt.iter().map(|&v| v == 3).collect();
            let edges = common::drivable_edges(&g, &d);
            let on_line = common::share_near(&g, &boundary, &edges, 3);
            let outlined = common::share_near(&g, &edges, &boundary, 3);
            // Lanelet2 maps draw curbstones where the asphalt goes on (between a lane and a
            // parking area, say): there about two thirds of them lie on the outline (measured
            // 0.65–0.71, and 0.85–0.89 of the outline on a boundary). Procedural curbs are the
            // outline (measured 1.000 both ways).
            let floor = if name == "karlsruhe" {
                [0.55, 0.75]
            } else {
                [0.99, 0.99]
            };
            assert!(
                on_line > floor[0] && outlined > floor[1],
                "{name} frame {frame}: {on_line:.3} of the boundary cells lie on the drivable \
                 outline, {outlined:.3} of the outline on a boundary"
            );
        }
    }
}
