//! World variety for real roads: raised islands (`sim --islands`), oblique side roads
//! (`sim --oblique`), parking lots (`sim --lots`) and wide roads (`sim --wide`) in procedural
//! worlds, and the ego turned off its route's heading (`sim --yaw-jitter`).

use genmapping::classes::ElementClass;
use genmapping::geometry::Rig;
use genmapping::geometry::polyline::{V2, in_polygon, polyline_distance};
use genmapping::grid::BevGrid;
use genmapping::sim::procedural::Variety;
use genmapping::sim::world::{BoxKind, Surface, SurfaceModel};
use genmapping::sim::{Simulator, procedural};

const ISLANDS: Variety = Variety {
    islands: true,
    oblique: false,
    lots: false,
    wide: false,
};

fn no_cameras() -> Rig {
    Rig {
        name: "none".into(),
        source: String::new(),
        cameras: vec![],
    }
}

#[test]
fn island_curbs_are_closed_boundaries_around_raised_ground_clear_of_the_ego() {
    let (mut medians, mut small, mut round) = (0, 0, 0);
    let curbs = |w: &genmapping::sim::World| -> Vec<Vec<V2>> {
        w.elements
            .iter()
            .filter(|e| e.class == ElementClass::Boundary && e.closed)
            .map(|e| e.points.iter().map(|p| V2::new(p[0], p[1])).collect())
            .collect()
    };
    for seed in 1..=30 {
        let plain = procedural::generate(seed, 300.0);
        assert!(
            curbs(&plain).is_empty(),
            "seed {seed}: islands without the option"
        );
        assert_eq!(plain.islands().count(), 0, "seed {seed}");
        let world = procedural::generate_with(seed, 300.0, ISLANDS);
        for o in curbs(&world) {
            // Just inside each curb the ground is raised; just outside it is asphalt.
            for (k, (a, b)) in o
                .iter()
                .zip(o.iter().cycle().skip(1))
                .enumerate()
                .step_by(3)
            {
                let t = b - a;
                if t.norm() < 0.2 {
                    continue;
                }
                let n = V2::new(-t.y, t.x).normalize() * 0.2;
                let mid = (a + b) / 2.0;
                let (inside, outside) = if in_polygon(mid + n, &o) {
                    (mid + n, mid - n)
                } else {
                    (mid - n, mid + n)
                };
                assert_ne!(
                    world.surface_at(inside.x, inside.y),
                    Surface::Road,
                    "seed {seed}: road inside an island's curb (edge {k})"
                );
                assert_eq!(
                    world.surface_at(outside.x, outside.y),
                    Surface::Road,
                    "seed {seed}: no road outside an island's curb (edge {k})"
                );
            }
            // The ego drives past, never over: half a car and a margin from every curb.
            let closed: Vec<V2> = o.iter().chain(o.first()).copied().collect();
            for p in world.ego_path.iter().step_by(2) {
                let d = polyline_distance(*p, &closed);
                assert!(
                    !in_polygon(*p, &o) && d > 1.0,
                    "seed {seed}: the ego passes {d:.2} m from a curb"
                );
            }
            let length: f64 = o
                .iter()
                .zip(o.iter().cycle().skip(1))
                .map(|(a, b)| (b - a).norm())
                .sum();
            match o.len() {
                32 => round += 1,
                _ if length > 60.0 => medians += 1,
                _ => small += 1,
            }
        }
    }
    assert!(
        medians > 0 && small > 0 && round > 0,
        "30 worlds: {medians} medians, {small} splitter or refuge islands, {round} central islands"
    );
}

#[test]
fn an_island_is_in_the_ground_truth_and_the_render_of_a_frame_that_sees_it() {
    // The first seed whose frame 0 grid holds a median or island curb near the ego.
    let grid = BevGrid::default();
    let rig = Rig::load(
        &std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../params/rigs/nuscenes.yaml"),
    )
    .unwrap()
    .resized(&[(160, 90); 6])
    .unwrap();
    let found = (1..=40).find_map(|seed| {
        let world = procedural::generate_with(seed, 120.0, ISLANDS);
        let sim = Simulator::new(world, &rig, grid, 0.5, seed, None);
        let (_, els) = sim.ground_truth(0);
        let near = els.iter().any(|e| {
            e.class == ElementClass::Boundary
                && e.points
                    .iter()
                    .any(|p| p[0].abs() < 10.0 && p[1].abs() < 5.0)
        });
        near.then_some((seed, sim))
    });
    let (seed, sim) = found.expect("a frame with an island curb within 10 m of the ego");
    let plain = Simulator::new(
        procedural::generate(seed, 120.0),
        &rig,
        grid,
        0.5,
        seed,
        None,
    );
    let (gt, _) = sim.ground_truth(0);
    let (gt_plain, _) = plain.ground_truth(0);
    let boundary = |g: &[u8]| g.iter().filter(|&&c| c == 3).count();
    assert!(
        boundary(&gt) > boundary(&gt_plain),
        "seed {seed}: islands add boundary cells ({} vs {})",
        boundary(&gt),
        boundary(&gt_plain)
    );
    // And the cameras see them: the renders differ.
    let a = sim.frame(0);
    let b = plain.frame(0);
    assert_ne!(a.images[0].rgb, b.images[0].rgb);
}

#[test]
fn yaw_jitter_turns_the_ego_within_its_bound_and_the_ground_truth_turns_with_it() {
    let grid = BevGrid::default();
    let world = procedural::generate(7, 200.0);
    let plain = Simulator::new(world.clone(), &no_cameras(), grid, 0.5, 7, None);
    let max = 30f64.to_radians();
    let turned = Simulator::new(world, &no_cameras(), grid, 0.5, 7, None).with_yaw_jitter(max);
    let mut offsets = Vec::new();
    for i in 0..20 {
        let (a, b) = (plain.pose(i), turned.pose(i));
        assert_eq!(
            (a.x, a.y),
            (b.x, b.y),
            "frame {i}: only the heading changes"
        );
        let d = (b.yaw - a.yaw + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        assert!(d.abs() <= max + 1e-12, "frame {i}: turned {d:.3} rad");
        offsets.push(d);
        // The ground truth is the plain frame's elements turned by the offset about the ego.
        let (_, els_a) = plain.ground_truth(i);
        let (_, els_b) = turned.ground_truth(i);
        let (c, s) = (d.cos(), d.sin());
        let pa = els_a.iter().flat_map(|e| e.points.clone());
        let near: Vec<[f64; 2]> = pa
            .filter(|p| p[0].abs() < 10.0 && p[1].abs() < 8.0)
            .collect();
        let lines: Vec<Vec<V2>> = els_b
            .iter()
            .map(|e| e.points.iter().map(|p| V2::new(p[0], p[1])).collect())
            .collect();
        for p in near.iter().step_by(5) {
            // base_link of the turned ego: the point rotated by −d.
            let q = V2::new(c * p[0] + s * p[1], -s * p[0] + c * p[1]);
            let best = lines
                .iter()
                .filter(|l| l.len() >= 2)
                .map(|l| polyline_distance(q, l))
                .fold(f64::INFINITY, f64::min);
            assert!(
                best < 0.05,
                "frame {i}: a ground-truth point moved off ({best:.3} m)"
            );
        }
    }
    let spread = offsets.iter().fold(0f64, |m, d| m.max(d.abs()));
    assert!(
        spread > 0.5 * max,
        "20 frames turned at most {spread:.3} rad"
    );
    // Seeded: the same drive turns the same way again.
    let again = Simulator::new(
        procedural::generate(7, 200.0),
        &no_cameras(),
        grid,
        0.5,
        7,
        None,
    )
    .with_yaw_jitter(max);
    assert_eq!(again.pose(5), turned.pose(5));
}

#[test]
fn oblique_side_roads_leave_at_angles_with_curbs_on_the_asphalt_edge() {
    let oblique = Variety {
        islands: false,
        oblique: true,
        lots: false,
        wide: false,
    };
    let mut angles = Vec::new();
    for seed in 1..=12 {
        let plain = procedural::generate(seed, 300.0);
        let same = procedural::generate_with(seed, 300.0, Variety::default());
        assert_eq!(
            plain.elements, same.elements,
            "seed {seed}: no variety, same world"
        );
        let world = procedural::generate_with(seed, 300.0, oblique);
        // Each side road's heading against the main road's where it leaves.
        let main = &world.roads[0].points;
        for side in world.roads.iter().skip(1) {
            let (a, b) = (side.points[0], side.points[side.points.len() - 1]);
            let k = (0..main.len() - 1)
                .min_by(|&i, &j| (main[i] - a).norm().total_cmp(&(main[j] - a).norm()))
                .unwrap();
            let t = (main[k + 1] - main[k]).normalize();
            let u = (b - a).normalize();
            angles.push(t.dot(&u).clamp(-1.0, 1.0).acos().to_degrees());
        }
        // Curbs run where asphalt meets raised ground (a corner's last few decimetres may
        // touch the other road's asphalt).
        for (name, w) in [("plain", &plain), ("oblique", &world)] {
            let (on_edge, total) = curb_samples(w);
            assert!(
                on_edge as f64 >= 0.98 * total as f64,
                "seed {seed}, {name}: {on_edge} of {total} curb samples on the asphalt's edge"
            );
        }
        // The ego stays on the asphalt.
        for p in world.ego_path.iter().step_by(3) {
            assert_eq!(world.surface_at(p.x, p.y), Surface::Road, "seed {seed}");
        }
    }
    assert!(
        angles.len() >= 6,
        "{} side roads in 12 worlds",
        angles.len()
    );
    assert!(
        angles.iter().all(|a| (29.0..=151.0).contains(a)),
        "{angles:?}"
    );
    let skew = angles.iter().filter(|a| (**a - 90.0).abs() > 20.0).count();
    assert!(skew * 3 >= angles.len(), "side-road angles {angles:?}");
}

#[test]
fn parking_lots_widen_the_asphalt_their_outline_is_boundary_and_their_paint_no_line() {
    let lots = Variety {
        lots: true,
        ..Variety::default()
    };
    // The option adds corridors to the plain world's and changes none of them.
    let corridors = |w: &genmapping::sim::World| match &w.surface {
        SurfaceModel::Corridors(cs) => cs.len(),
        SurfaceModel::Polygons { .. } => 0,
    };
    let boundary_m = |w: &genmapping::sim::World| -> f64 {
        w.elements
            .iter()
            .filter(|e| e.class == ElementClass::Boundary)
            .flat_map(|e| e.points.windows(2))
            .map(|p| V2::new(p[1][0] - p[0][0], p[1][1] - p[0][1]).norm())
            .sum()
    };
    let lines = |w: &genmapping::sim::World| -> Vec<(ElementClass, Vec<[f64; 2]>)> {
        w.elements
            .iter()
            .filter(|e| e.class != ElementClass::Boundary)
            .map(|e| (e.class, e.points.clone()))
            .collect()
    };
    let mut placed = 0;
    for seed in 1..=12 {
        let plain = procedural::generate(seed, 300.0);
        let world = procedural::generate_with(seed, 300.0, lots);
        // Lots add no lane line or crossing, and the ego drives the same route.
        assert_eq!(lines(&plain), lines(&world), "seed {seed}");
        assert_eq!(plain.ego_path, world.ego_path, "seed {seed}");
        // Each lot is two corridors: its stadium and its driveway.
        let added = corridors(&world) - corridors(&plain);
        assert_eq!(added % 2, 0, "seed {seed}");
        placed += added / 2;
        if added > 0 {
            // The outline adds road boundary, the stall lines add paint.
            assert!(
                boundary_m(&world) > boundary_m(&plain) + 30.0,
                "seed {seed}"
            );
            assert!(world.paint.len() > plain.paint.len(), "seed {seed}");
        }
        // Every curb, the lots' included, runs where asphalt meets raised ground, and every
        // edge of the asphalt has its curb.
        let (on_edge, total) = curb_samples(&world);
        assert!(
            on_edge as f64 >= 0.98 * total as f64,
            "seed {seed}: {on_edge} of {total} curb samples on the asphalt's edge"
        );
        for (name, w) in [("plain", &plain), ("lots", &world)] {
            let (labelled, edges) = labelled_edges(w);
            assert!(
                labelled as f64 >= 0.98 * edges as f64,
                "seed {seed}, {name}: {labelled} of {edges} asphalt edge samples have a curb"
            );
        }
        // Parked cars, in lots and at curbs, stand on asphalt, all four corners.
        for b in world
            .boxes
            .iter()
            .filter(|b| b.kind == BoxKind::Vehicle && b.motion.is_none())
        {
            let (t, n) = (
                V2::new(b.yaw.cos(), b.yaw.sin()) * (b.size[0] / 2.0),
                V2::new(-b.yaw.sin(), b.yaw.cos()) * (b.size[1] / 2.0),
            );
            for c in [t + n, t - n, -t + n, -t - n] {
                let p = b.center + c;
                assert_eq!(
                    world.surface_at(p.x, p.y),
                    Surface::Road,
                    "seed {seed}: a parked car off the asphalt at {p:?}"
                );
            }
        }
        let again = procedural::generate_with(seed, 300.0, lots);
        assert_eq!(again.elements, world.elements, "seed {seed}");
        assert_eq!(again.paint, world.paint, "seed {seed}");
    }
    assert!(placed >= 6, "{placed} lots in 12 worlds");
}

/// Samples of the asphalt's edge on a 0.5 m lattice within 40 m of the main road, away from
/// its ends and the side roads' (whose round ends are beyond any grid and unlabelled):
/// (within 0.75 m of a boundary, total).
fn labelled_edges(world: &genmapping::sim::World) -> (usize, usize) {
    let road = |p: V2| world.surface_at(p.x, p.y) == Surface::Road;
    let main = &world.roads[0].points;
    let inner = &main[20..main.len() - 20];
    let ends = [main[0], main[main.len() - 1]];
    let boundaries: Vec<Vec<V2>> = world
        .elements
        .iter()
        .filter(|e| e.class == ElementClass::Boundary)
        .map(|e| {
            let mut p: Vec<V2> = e.points.iter().map(|q| V2::new(q[0], q[1])).collect();
            if e.closed {
                p.push(p[0]);
            }
            p
        })
        .collect();
    let (lo, hi) = inner.iter().fold(
        (V2::new(f64::MAX, f64::MAX), V2::new(f64::MIN, f64::MIN)),
        |(lo, hi), p| (lo.inf(p), hi.sup(p)),
    );
    let (mut labelled, mut total) = (0, 0);
    let step = 0.5;
    let (nx, ny) = (
        ((hi.x - lo.x + 80.0) / step) as usize,
        ((hi.y - lo.y + 80.0) / step) as usize,
    );
    for i in 0..nx {
        for j in 0..ny {
            let p = V2::new(lo.x - 40.0 + i as f64 * step, lo.y - 40.0 + j as f64 * step);
            let here = road(p);
            let edge = here != road(p + V2::new(step, 0.0)) || here != road(p + V2::new(0.0, step));
            if !edge
                || polyline_distance(p, inner) > 40.0
                || ends.iter().any(|e| (p - e).norm() < 50.0)
            {
                continue;
            }
            total += 1;
            if boundaries.iter().any(|b| polyline_distance(p, b) < 0.75) {
                labelled += 1;
            }
        }
    }
    (labelled, total)
}

/// Curb samples every 2 m of a world's boundaries: (on the asphalt's edge, total).
fn curb_samples(world: &genmapping::sim::World) -> (usize, usize) {
    let road = |p: V2| world.surface_at(p.x, p.y) == Surface::Road;
    let (mut on_edge, mut total) = (0, 0);
    for e in world
        .elements
        .iter()
        .filter(|e| e.class == ElementClass::Boundary)
    {
        let pts: Vec<V2> = e.points.iter().map(|p| V2::new(p[0], p[1])).collect();
        for w in pts.windows(2).step_by(4) {
            let t = w[1] - w[0];
            if t.norm() < 0.2 {
                continue;
            }
            let n = V2::new(-t.y, t.x).normalize() * 0.25;
            let m = (w[0] + w[1]) / 2.0;
            total += 1;
            if road(m + n) != road(m - n) {
                on_edge += 1;
            }
        }
    }
    (on_edge, total)
}

/// Signed offsets (metres, left positive) at which the ego's lateral line at `t` seconds
/// crosses elements of `class`, within 20 m.
fn lateral_crossings(w: &genmapping::sim::World, t: f64, class: ElementClass) -> Vec<f64> {
    let (x, y, yaw) = w.ego_pose_at(t);
    let (o, n) = (V2::new(x, y), V2::new(-yaw.sin(), yaw.cos()));
    let mut out = Vec::new();
    for e in w.elements.iter().filter(|e| e.class == class) {
        let pts: Vec<V2> = e.points.iter().map(|p| V2::new(p[0], p[1])).collect();
        for s in pts.windows(2) {
            // o + u·n = s0 + v·(s1 − s0), v in [0, 1).
            let d = s[1] - s[0];
            let den = n.x * (-d.y) - n.y * (-d.x);
            if den.abs() < 1e-9 {
                continue;
            }
            let r = s[0] - o;
            let u = (r.x * (-d.y) - r.y * (-d.x)) / den;
            let v = (n.x * r.y - n.y * r.x) / den;
            if (0.0..1.0).contains(&v) && u.abs() <= 20.0 {
                out.push(u);
            }
        }
    }
    out.sort_by(f64::total_cmp);
    out
}

#[test]
fn wide_roads_put_the_ego_in_any_of_up_to_four_lanes_and_the_curb_anywhere() {
    let wide = Variety {
        wide: true,
        ..Variety::default()
    };
    // Per world: the distance from the ego to the nearest road edge on its right, and the
    // number of lane lines between the two curbs, on the straight a few seconds into the
    // route (the median over three poses, so a junction mouth at one does not decide).
    let profile = |w: &genmapping::sim::World| -> Option<(f64, usize)> {
        let mut right = Vec::new();
        let mut lines = Vec::new();
        for t in [2.0, 6.0, 10.0] {
            let b = lateral_crossings(w, t, ElementClass::Boundary);
            let (Some(&r), Some(&l)) =
                (b.iter().rfind(|&&u| u < 0.0), b.iter().find(|&&u| u > 0.0))
            else {
                continue;
            };
            let d = lateral_crossings(w, t, ElementClass::Divider);
            // The ego drives in a lane: no lane line under it.
            assert!(
                d.iter().all(|u| u.abs() > 1.2),
                "{} seed {}: lane line {d:?} under the ego",
                w.kind,
                w.seed
            );
            right.push(-r);
            lines.push(d.iter().filter(|&&u| u > r && u < l).count());
        }
        if right.len() < 2 {
            return None;
        }
        right.sort_by(f64::total_cmp);
        lines.sort();
        Some((right[right.len() / 2], lines[lines.len() / 2]))
    };
    let (mut plain_right, mut wide_right, mut wide_lines) = (Vec::new(), Vec::new(), Vec::new());
    for seed in 1..=40 {
        let plain = procedural::generate(seed, 300.0);
        let w = procedural::generate_with(seed, 300.0, wide);
        assert_eq!(
            w.elements,
            procedural::generate_with(seed, 300.0, wide).elements,
            "seed {seed}: deterministic"
        );
        if let Some((r, _)) = profile(&plain) {
            plain_right.push(r);
        }
        if let Some((r, n)) = profile(&w) {
            wide_right.push(r);
            wide_lines.push(n);
        }
    }
    let span = |v: &[f64]| {
        (
            v.iter().copied().fold(f64::INFINITY, f64::min),
            v.iter().copied().fold(0.0, f64::max),
        )
    };
    let (_, plain_hi) = span(&plain_right);
    let (wide_lo, wide_hi) = span(&wide_right);
    assert!(plain_right.len() >= 30 && wide_right.len() >= 30);
    // The plain worlds' right edge lies 2–8 m from the ego; wide worlds reach 10 m and more.
    assert!(plain_hi < 8.0, "plain right edges {plain_right:?}");
    assert!(
        wide_lo < 4.0 && wide_hi > 9.5,
        "wide right edges {wide_right:?}"
    );
    // A third of the wide worlds put the right edge more than 5 m away, twice the plain share.
    let beyond_5m = |v: &[f64]| v.iter().filter(|&&r| r > 5.0).count() as f64 / v.len() as f64;
    assert!(
        beyond_5m(&wide_right) >= 0.3 && beyond_5m(&wide_right) >= 2.0 * beyond_5m(&plain_right),
        "right edges beyond 5 m: plain {plain_right:?}, wide {wide_right:?}"
    );
    // One to four lanes each way: from one line (a centre line) to seven between the curbs.
    assert!(
        wide_lines.iter().any(|&n| n >= 5),
        "lane lines {wide_lines:?}"
    );
    assert!(
        wide_lines.iter().any(|&n| n <= 1),
        "lane lines {wide_lines:?}"
    );
}
