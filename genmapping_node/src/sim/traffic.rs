//! Variety in the traffic, drawn from the seed: heavy vehicles (buses and box trucks) among
//! the cars.
//!
//! A 3–4 m tall bus or truck beside the ego smears across a large part of the IPM grid, over
//! the curb it is parked at; real streets have them (scene-0523: "oncoming bus, parked
//! trucks"), the plain worlds' cars and vans stand at most 2.5 m.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::world::{BoxKind, World};
use crate::geometry::polyline::{point_at, polyline_distance};

/// Bus and truck body colours (linear reflectance): white, transit blue, school yellow,
/// red, grey.
const HEAVY_COLORS: [[f32; 3]; 5] = [
    [0.62, 0.62, 0.6],
    [0.08, 0.16, 0.38],
    [0.6, 0.42, 0.05],
    [0.4, 0.05, 0.04],
    [0.3, 0.3, 0.32],
];

/// How far from the ego's path a moving vehicle must drive to become heavy: never the ego's
/// own lane, where a lengthened lead car could reach the ego.
const OTHER_LANE_M: f64 = 2.0;

impl World {
    /// The same world with about a third of its parked cars, and of the moving cars outside
    /// the ego's lane, turned into buses (10.5–12.5 m long, 3.0–3.3 m tall) or box trucks
    /// (6.5–9 m, 3.2–3.8 m), about their own centres. The draws come from their own stream,
    /// so the rest of the world is the plain one's; the ground truth is unchanged.
    pub fn with_heavy_vehicles(mut self) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ 0x8ea7_b05e_71c3);
        let ego_path = &self.ego_path;
        for b in self.boxes.iter_mut().filter(|b| b.kind == BoxKind::Vehicle) {
            if let Some(m) = &b.motion
                && polyline_distance(point_at(&m.path, &m.s, m.s0).0, ego_path) < OTHER_LANE_M
            {
                continue;
            }
            if !rng.random_bool(0.33) {
                continue;
            }
            b.size = if rng.random_bool(0.5) {
                [
                    rng.random_range(10.5..12.5),
                    2.55,
                    rng.random_range(3.0..3.3),
                ]
            } else {
                [
                    rng.random_range(6.5..9.0),
                    rng.random_range(2.3..2.6),
                    rng.random_range(3.2..3.8),
                ]
            };
            b.color = HEAVY_COLORS[rng.random_range(0..HEAVY_COLORS.len())];
        }
        self
    }
}

#[cfg(test)]
mod tests {
    use crate::sim::procedural;
    use crate::sim::world::BoxKind;

    #[test]
    fn heavy_vehicles_lengthen_some_cars_and_leave_the_rest_alone() {
        let plain = procedural::generate(9, 200.0);
        let world = procedural::generate(9, 200.0).with_heavy_vehicles();
        assert_eq!(
            world.elements, plain.elements,
            "vehicles are not map elements"
        );
        assert_eq!(world.boxes.len(), plain.boxes.len());
        let mut heavy = 0;
        for (a, b) in plain.boxes.iter().zip(&world.boxes) {
            assert_eq!(
                (a.center.x, a.center.y, a.yaw),
                (b.center.x, b.center.y, b.yaw)
            );
            if a.size != b.size {
                assert_eq!(a.kind, BoxKind::Vehicle);
                assert!(b.size[0] >= 6.5 && b.size[2] >= 3.0, "{:?}", b.size);
                heavy += 1;
            }
        }
        let vehicles = plain
            .boxes
            .iter()
            .filter(|b| b.kind == BoxKind::Vehicle)
            .count();
        assert!(
            heavy >= 2 && heavy < vehicles,
            "{heavy} of {vehicles} vehicles made heavy"
        );
        // The same seed draws the same traffic.
        let again = procedural::generate(9, 200.0).with_heavy_vehicles();
        let sizes = |w: &crate::sim::World| w.boxes.iter().map(|b| b.size).collect::<Vec<_>>();
        assert_eq!(sizes(&again), sizes(&world));
    }
}
