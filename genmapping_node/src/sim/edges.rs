//! Variety at a world's road edges, drawn from the seed: curb stones and paving, street
//! furniture (lamp and sign poles, trees, concrete barriers and site fences) and a city
//! frontage (tall buildings right behind the sidewalk).
//!
//! Seen through IPM, anything standing up smears outward from the camera into long streaks
//! across the grid: a pole becomes a thin line, a barrier or fence a band that starts at the
//! road edge. Real frames are full of them; the plain worlds have open sidewalks and set-back
//! buildings only.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::world::{BoxKind, SimBox, Surface, World};
use crate::geometry::polyline::{V2, arc_lengths, point_at};

/// How far out from the ego's path a road edge is looked for, metres.
const MAX_EDGE_M: f64 = 14.0;

/// The road edge `side` (+1 left, −1 right) of the route at arc length `s`: the first point
/// off the asphalt along the normal, with the route's tangent and the outward normal.
fn edge_at(world: &World, s_route: &[f64], s: f64, side: f64) -> Option<(V2, V2, V2)> {
    let (p, t) = point_at(&world.ego_path, s_route, s);
    let n = V2::new(-t.y, t.x) * side;
    let mut d = 0.5;
    while d < MAX_EDGE_M {
        let q = p + n * d;
        if world.surface_at(q.x, q.y) != Surface::Road {
            return Some((q, t, n));
        }
        d += 0.1;
    }
    None
}

/// Whether an upright box at `c`, `half_len` along `t` and `half_w` along `n` either side,
/// stands clear of the asphalt.
fn off_road(world: &World, c: V2, t: V2, n: V2, half_len: f64, half_w: f64) -> bool {
    [
        (1.0, 1.0),
        (1.0, -1.0),
        (-1.0, 1.0),
        (-1.0, -1.0),
        (0.0, 0.0),
    ]
    .iter()
    .all(|&(a, b)| {
        let q = c + t * (a * half_len) + n * (b * half_w);
        world.surface_at(q.x, q.y) != Surface::Road
    })
}

/// A fixture box standing on the raised ground.
fn fixture(world: &World, c: V2, yaw: f64, size: [f64; 3], z0: f64, color: [f32; 3]) -> SimBox {
    SimBox {
        center: c,
        z0: z0 + world.curb_height,
        size,
        yaw,
        color,
        kind: BoxKind::Fixture,
        motion: None,
    }
}

impl World {
    /// The same world with its road edges drawn from the seed: curb stones bright, dark or
    /// the paving's own tone, curbs 8–22 cm high, sidewalks of light or dark concrete, brick or
    /// asphalt, verges lush or dry.
    ///
    /// Real road edges are mostly a change of surface, while the plain palette's curb face
    /// draws the same bright stripe beside every road. The draws come from their own stream,
    /// so the rest of the world is the plain one's.
    pub fn with_varied_edges(mut self) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ 0xed9e_5c0b_b5a7);
        let pal = &mut self.palette;
        let a = pal.asphalt[0];
        let k: f32 = rng.random_range(0.0..1.0);
        pal.sidewalk = if k < 0.35 {
            let t: f32 = rng.random_range(0.32..0.52);
            [t, t * 0.98, t * 0.95]
        } else if k < 0.6 {
            let t: f32 = rng.random_range(0.2..0.3);
            [t, t * 0.97, t * 0.93]
        } else if k < 0.8 {
            let t: f32 = rng.random_range(0.3..0.45);
            [t, t * 0.58, t * 0.45]
        } else {
            // Asphalt footways, a shade off the carriageway.
            let t = a * rng.random_range(1.1..1.5);
            [t, t, t * 1.02]
        };
        let k: f32 = rng.random_range(0.0..1.0);
        pal.curb = if k < 0.3 {
            let t: f32 = rng.random_range(0.5..0.68);
            [t, t, t * 0.97]
        } else if k < 0.55 {
            let t: f32 = rng.random_range(0.16..0.3);
            [t, t, t * 1.02]
        } else {
            pal.sidewalk.map(|c| c * rng.random_range(0.85..1.15))
        };
        let g: f32 = rng.random_range(0.6..1.3);
        let dry: f32 = rng.random_range(0.0..0.6);
        pal.grass = [
            (0.18 + 0.12 * dry) * g,
            0.32 * g * (1.0 - 0.25 * dry),
            0.12 * g,
        ];
        self.curb_height = rng.random_range(0.08..0.22);
        self
    }

    /// The same world with street furniture along both edges of the ego's route: poles every
    /// 12–40 m, trees in some worlds, and on some sides a run of concrete barriers or a site
    /// fence at the curb. The draws come from their own stream, so the rest of the world is
    /// the plain one's; the ground truth is unchanged (furniture is not a map element).
    pub fn with_street_furniture(mut self) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ 0xf0e1_7a3c_22d4);
        let s_route = arc_lengths(&self.ego_path);
        let len = *s_route.last().unwrap_or(&0.0);
        let mut boxes = Vec::new();
        let trees = rng.random_bool(0.5);
        for side in [1.0, -1.0] {
            // Poles: lamp posts and sign posts just behind the curb.
            let pole_gap: (f64, f64) = (12.0, rng.random_range(20.0..40.0));
            let mut s = rng.random_range(0.0..pole_gap.1);
            while s < len {
                if let Some((e, t, n)) = edge_at(&self, &s_route, s, side) {
                    let c = e + n * rng.random_range(0.3..0.9);
                    if off_road(&self, c, t, n, 0.1, 0.1) {
                        let tone: f32 = rng.random_range(0.12..0.5);
                        let w = rng.random_range(0.12..0.3);
                        let h = rng.random_range(3.0..8.0);
                        boxes.push(fixture(&self, c, 0.0, [w, w, h], 0.0, [tone; 3]));
                    }
                }
                s += rng.random_range(pole_gap.0..pole_gap.1);
            }
            // Trees: a trunk and a crown, further back on the sidewalk or verge.
            if trees {
                let mut s = rng.random_range(0.0..15.0);
                while s < len {
                    if let Some((e, t, n)) = edge_at(&self, &s_route, s, side) {
                        let c = e + n * rng.random_range(1.0..2.5);
                        if off_road(&self, c, t, n, 0.2, 0.2) {
                            let trunk = rng.random_range(2.0..3.5);
                            let crown = rng.random_range(2.5..5.0);
                            let g: f32 = rng.random_range(0.6..1.2);
                            boxes.push(fixture(
                                &self,
                                c,
                                0.0,
                                [0.3, 0.3, trunk],
                                0.0,
                                [0.2, 0.14, 0.09],
                            ));
                            boxes.push(fixture(
                                &self,
                                c,
                                rng.random_range(0.0..1.5),
                                [crown, crown, crown * rng.random_range(0.6..1.0)],
                                trunk,
                                [0.1 * g, 0.2 * g, 0.07 * g],
                            ));
                        }
                    }
                    s += rng.random_range(7.0..18.0);
                }
            }
            // A run of barriers or fence: construction sites, works, bridges.
            if rng.random_bool(0.35) {
                let fence = rng.random_bool(0.4);
                let (h, w, seg) = if fence {
                    (rng.random_range(1.8..3.0), 0.1, rng.random_range(2.5..3.5))
                } else {
                    (rng.random_range(0.8..1.1), 0.6, rng.random_range(3.0..6.0))
                };
                let tone: f32 = rng.random_range(0.35..0.7);
                let color = if fence && rng.random_bool(0.5) {
                    [tone * 0.8, tone * 0.35, tone * 0.25]
                } else {
                    [tone, tone * 0.98, tone * 0.94]
                };
                let start = rng.random_range(0.0..len * 0.6);
                let stop = start + rng.random_range(40.0..120.0);
                let mut s = start;
                while s < stop.min(len) {
                    if let Some((e, t, n)) = edge_at(&self, &s_route, s, side) {
                        let c = e + n * (w / 2.0 + 0.05);
                        if off_road(&self, c, t, n, seg / 2.0, w / 2.0) {
                            let yaw = t.y.atan2(t.x);
                            boxes.push(fixture(&self, c, yaw, [seg, w, h], 0.0, color));
                        }
                    }
                    s += seg + 0.1;
                }
            }
        }
        self.boxes.extend(boxes);
        self
    }
}

/// Whether the footprint of an upright box at `c` (`half_len` along `t`, `half_w` along `n`
/// either side) is clear of the asphalt at every point of a 2 m lattice over it, so a long
/// building neither bridges a side road nor cuts into the inside of a bend.
fn footprint_off_road(world: &World, c: V2, t: V2, n: V2, half_len: f64, half_w: f64) -> bool {
    const LATTICE_M: f64 = 2.0;
    let steps = |half: f64| (2.0 * half / LATTICE_M).ceil().max(1.0) as i32;
    let (sl, sw) = (steps(half_len), steps(half_w));
    (0..=sl).all(|i| {
        (0..=sw).all(|j| {
            let a = -half_len + 2.0 * half_len * f64::from(i) / f64::from(sl);
            let b = -half_w + 2.0 * half_w * f64::from(j) / f64::from(sw);
            let q = c + t * a + n * b;
            world.surface_at(q.x, q.y) != Surface::Road
        })
    })
}

impl World {
    /// The same world with a city frontage along both edges of the ego's route: buildings
    /// 10–55 m tall, 2–6 m behind the road edge, in near-continuous runs of glass, brick and
    /// concrete. The draws come from their own stream, so the rest of the world is the plain
    /// one's; the ground truth is unchanged (buildings are not map elements).
    ///
    /// Real downtown frames (Boston Seaport) are walled by towers a sidewalk's width from the
    /// curb, whose IPM smear covers the grid from 8 m out, where the plain worlds' low,
    /// set-back blocks leave the sidewalk and verge in plain view.
    pub fn with_city_frontage(mut self) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ 0xc17e_f2a9_4b61);
        let s_route = arc_lengths(&self.ego_path);
        let len = *s_route.last().unwrap_or(&0.0);
        let mut boxes = Vec::new();
        for side in [1.0, -1.0] {
            let mut s = rng.random_range(0.0..10.0);
            while s < len {
                let l: f64 = rng.random_range(12.0..40.0);
                if let Some((e, t, n)) = edge_at(&self, &s_route, s + l / 2.0, side) {
                    let back = rng.random_range(2.0..6.0);
                    let depth = rng.random_range(10.0..20.0);
                    let c = e + n * (back + depth / 2.0);
                    if footprint_off_road(&self, c, t, n, l / 2.0, depth / 2.0) {
                        let k: f32 = rng.random_range(0.0..1.0);
                        let color = if k < 0.35 {
                            // Glass and steel.
                            let v: f32 = rng.random_range(0.15..0.35);
                            [v * 0.85, v * 0.95, v * 1.1]
                        } else if k < 0.6 {
                            let v: f32 = rng.random_range(0.35..0.6);
                            [v, v * 0.55, v * 0.4]
                        } else {
                            let v: f32 = rng.random_range(0.4..0.75);
                            [v, v * 0.97, v * 0.9]
                        };
                        boxes.push(SimBox {
                            center: c,
                            z0: 0.0,
                            size: [l, depth, rng.random_range(10.0..55.0)],
                            yaw: t.y.atan2(t.x),
                            color,
                            kind: BoxKind::Building,
                            motion: None,
                        });
                    }
                }
                // Mostly continuous frontage, with the odd alley or plaza.
                s += l + if rng.random_bool(0.7) {
                    rng.random_range(0.0..1.5)
                } else {
                    rng.random_range(4.0..15.0)
                };
            }
        }
        self.boxes.extend(boxes);
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::procedural;

    #[test]
    fn varied_edges_change_the_edge_materials_only() {
        let plain = procedural::generate(11, 200.0);
        let varied: Vec<World> = (11..19)
            .map(|s| procedural::generate(s, 200.0).with_varied_edges())
            .collect();
        let first = &varied[0];
        assert_eq!(first.elements, plain.elements);
        assert_eq!(first.boxes.len(), plain.boxes.len());
        assert_eq!(first.palette.asphalt, plain.palette.asphalt);
        assert!((0.08..0.22).contains(&first.curb_height));
        // Across worlds the curb face spans dark granite to bright concrete, and is not
        // always brighter than the paving beside it.
        let curbs: Vec<f32> = varied.iter().map(|w| w.palette.curb[0]).collect();
        let lo = curbs.iter().copied().fold(f32::INFINITY, f32::min);
        let hi = curbs.iter().copied().fold(0.0, f32::max);
        assert!(lo < 0.35 && hi > 0.45, "curb tones {curbs:?}");
        assert!(
            varied
                .iter()
                .any(|w| w.palette.curb[0] <= w.palette.sidewalk[0] * 1.05)
        );
        let again = procedural::generate(11, 200.0).with_varied_edges();
        assert_eq!(again.palette.curb, first.palette.curb);
        assert_eq!(again.curb_height, first.curb_height);
    }

    #[test]
    fn furniture_stands_off_the_asphalt_and_leaves_the_rest_alone() {
        let plain = procedural::generate(7, 200.0);
        let world = procedural::generate(7, 200.0).with_street_furniture();
        assert_eq!(
            world.elements, plain.elements,
            "furniture is not a map element"
        );
        let key = |bs: &[SimBox]| {
            bs.iter()
                .map(|b| (b.center.x, b.center.y))
                .collect::<Vec<_>>()
        };
        assert!(world.boxes.len() > plain.boxes.len());
        assert_eq!(key(&world.boxes[..plain.boxes.len()]), key(&plain.boxes));
        let added = &world.boxes[plain.boxes.len()..];
        assert!(added.iter().all(|b| b.kind == BoxKind::Fixture));
        let poles = added
            .iter()
            .filter(|b| b.size[2] >= 3.0 && b.size[0] < 0.35)
            .count();
        assert!(poles >= 10, "{poles} poles along 200 m of two road sides");
        for b in added {
            assert_ne!(
                world.surface_at(b.center.x, b.center.y),
                Surface::Road,
                "a fixture at {:?} stands on the road",
                b.center
            );
        }
        // The same seed draws the same furniture.
        let again = procedural::generate(7, 200.0).with_street_furniture();
        assert_eq!(key(&again.boxes), key(&world.boxes));
    }

    #[test]
    fn city_frontage_walls_the_route_off_the_asphalt_and_leaves_the_rest_alone() {
        let plain = procedural::generate(5, 200.0);
        let world = procedural::generate(5, 200.0).with_city_frontage();
        assert_eq!(
            world.elements, plain.elements,
            "buildings are not map elements"
        );
        let key = |bs: &[SimBox]| {
            bs.iter()
                .map(|b| (b.center.x, b.center.y, b.size[2]))
                .collect::<Vec<_>>()
        };
        assert_eq!(key(&world.boxes[..plain.boxes.len()]), key(&plain.boxes));
        let added = &world.boxes[plain.boxes.len()..];
        assert!(added.iter().all(|b| b.kind == BoxKind::Building));
        // Both sides of 200 m of route are mostly walled: at least 200 m of frontage.
        let frontage: f64 = added.iter().map(|b| b.size[0]).sum();
        assert!(frontage >= 200.0, "{frontage} m of frontage");
        assert!(added.iter().any(|b| b.size[2] > 30.0), "no tower");
        for b in added {
            let (sy, cy) = b.yaw.sin_cos();
            let (t, n) = (V2::new(cy, sy), V2::new(-sy, cy));
            assert!(
                footprint_off_road(&world, b.center, t, n, b.size[0] / 2.0, b.size[1] / 2.0),
                "a building at {:?} stands on the road",
                b.center
            );
        }
        // The same seed draws the same frontage.
        let again = procedural::generate(5, 200.0).with_city_frontage();
        assert_eq!(key(&again.boxes), key(&world.boxes));
    }
}
