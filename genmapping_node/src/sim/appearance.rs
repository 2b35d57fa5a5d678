//! Domain randomisation of the renderer: how one drive looks beyond its world's palette.
//!
//! Real roads are not the renderer's clean asphalt under a clear sky: trees and buildings throw
//! shadows across lanes and curbs, paint wears off and is often yellow, asphalt is cracked,
//! sealed and patched, the sky is overcast or the sun low, and the car pitches and rolls on its
//! springs so the calibration is off by a degree or two. A network that only ever saw the clean
//! look marks noise on real frames; drawn per drive from its seed, these make it see the
//! variety. [`Appearance::PLAIN`] is the look without any of it.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::render::{hash01, value_noise};

/// The randomised look of one drive (all fractions in [0, 1]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Appearance {
    /// Share of the light that is ambient (skylight): 0.5 clear, near 1 overcast.
    pub ambient: f32,
    /// Fraction of the ground under canopy and building shadow.
    pub shadow_cover: f32,
    /// Size of the shadow blobs, metres.
    pub shadow_scale: f64,
    /// Stretch of the shadows along the sun's azimuth (a low sun gives long shadows).
    pub shadow_stretch: f64,
    /// Direct light left inside a shadow.
    pub shadow_light: f32,
    /// How much of the paint is worn away where it is most worn.
    pub paint_wear: f32,
    /// Paint colour multiplier (white, or yellow for a drive with yellow markings).
    pub paint_tint: [f32; 3],
    /// Density of cracks and sealed (tar) seams on the asphalt.
    pub cracks: f32,
    /// Fraction of the asphalt under repair patches of another tone.
    pub patches: f32,
    /// Extra per-frame gain range of the whole exposure (dusk, bright sun).
    pub frame_gain: (f32, f32),
    /// Largest body pitch and roll of the car per frame, radians (IPM misregistration).
    pub max_tilt: f64,
    /// Largest body heave per frame, metres.
    pub max_heave: f64,
    /// Seed of the noise fields.
    pub seed: u64,
}

impl Appearance {
    /// The renderer's look without randomisation: clear sky, no shadows, fresh white paint,
    /// no cracks or patches, the calibration exact.
    pub const PLAIN: Self = Self {
        ambient: 0.5,
        shadow_cover: 0.0,
        shadow_scale: 4.0,
        shadow_stretch: 1.0,
        shadow_light: 1.0,
        paint_wear: 0.0,
        paint_tint: [1.0; 3],
        cracks: 0.0,
        patches: 0.0,
        frame_gain: (1.0, 1.0),
        max_tilt: 0.0,
        max_heave: 0.0,
        seed: 0,
    };

    /// A random look for the drive of `seed`.
    pub fn random(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xA99E_A7A7);
        let overcast = rng.random_bool(0.3);
        let yellow = rng.random_bool(0.3);
        let dusk = rng.random_bool(0.2);
        Self {
            ambient: if overcast {
                rng.random_range(0.8..0.95)
            } else {
                rng.random_range(0.35..0.6)
            },
            shadow_cover: if overcast || rng.random_bool(0.25) {
                0.0
            } else {
                rng.random_range(0.1..0.5)
            },
            shadow_scale: rng.random_range(1.5..8.0),
            shadow_stretch: rng.random_range(1.0..2.5),
            shadow_light: rng.random_range(0.0..0.4),
            paint_wear: rng.random_range(0.0..0.9),
            paint_tint: if yellow {
                [
                    1.0,
                    rng.random_range(0.75..0.9),
                    rng.random_range(0.2..0.45),
                ]
            } else {
                let k = rng.random_range(0.7..1.0);
                [k, k, k * rng.random_range(0.95..1.0)]
            },
            cracks: rng.random_range(0.0..1.0),
            patches: rng.random_range(0.0..0.35),
            frame_gain: if dusk { (0.45, 0.75) } else { (0.8, 1.25) },
            max_tilt: rng.random_range(0.5f64..2.5).to_radians(),
            max_heave: rng.random_range(0.0..0.06),
            seed: rng.random(),
        }
    }

    /// Direct light reaching ground point `p` (1 lit, `shadow_light` in a shadow); `sun_az` is
    /// the sun's azimuth, along which the blobs stretch.
    #[inline]
    pub fn light_at(&self, p: [f64; 2], sun_az: f64) -> f32 {
        if self.shadow_cover <= 0.0 {
            return 1.0;
        }
        let (c, s) = (sun_az.cos(), sun_az.sin());
        let along = (c * p[0] + s * p[1]) / (self.shadow_scale * self.shadow_stretch);
        let across = (-s * p[0] + c * p[1]) / self.shadow_scale;
        // Two octaves: blob outlines with ragged, leafy edges.
        let n = 0.7 * value_noise(along, across, self.seed ^ 0x5AD0)
            + 0.3 * value_noise(along * 4.0, across * 4.0, self.seed ^ 0x5AD1);
        // Value noise is roughly bell-shaped about ½: this threshold covers about `shadow_cover`.
        let edge = 0.5 + 0.45 * (0.5 - self.shadow_cover);
        let t = ((n - edge) / 0.03).clamp(0.0, 1.0);
        1.0 - t * (1.0 - self.shadow_light)
    }

    /// Multiplier of the asphalt's tone at `p`: sealed seams and cracks darker, repair
    /// patches lighter or darker than the road around them.
    #[inline]
    pub fn asphalt_at(&self, p: [f64; 2]) -> f32 {
        let mut k = 1.0;
        if self.patches > 0.0 {
            // Patches: axis-aligned cells of 2–4 m, a few of them resurfaced.
            let (cx, cy) = ((p[0] / 3.0).floor() as i64, (p[1] / 2.2).floor() as i64);
            let h = hash01(cx, cy, self.seed ^ 0xFA7C);
            if h < self.patches {
                k *= 0.75 + 0.5 * hash01(cx, cy, self.seed ^ 0xFA7D);
            }
        }
        if self.cracks > 0.0 {
            // Ridges of value noise are thin meandering lines: cracks, and tar seams where the
            // ridge is wide.
            let n = value_noise(p[0] / 2.5, p[1] / 2.5, self.seed ^ 0xC7AC);
            let width = 0.006 + 0.02 * self.cracks;
            if (n - 0.5).abs() < width {
                k *= 0.55;
            }
        }
        k
    }

    /// How much paint is left at `p` (1 fresh, 0 gone).
    #[inline]
    pub fn paint_at(&self, p: [f64; 2]) -> f32 {
        if self.paint_wear <= 0.0 {
            return 1.0;
        }
        let coarse = value_noise(p[0] / 1.5, p[1] / 1.5, self.seed ^ 0x9A17);
        let fine = hash01(
            (p[0] / 0.04).floor() as i64,
            (p[1] / 0.04).floor() as i64,
            self.seed ^ 0x9A18,
        );
        (1.0 - self.paint_wear * (0.6 * coarse + 0.4 * fine)).clamp(0.0, 1.0)
    }

    /// The car's body pose error in frame `index`: (roll, pitch, heave), radians and metres.
    pub fn body_jitter(&self, index: usize) -> (f64, f64, f64) {
        if self.max_tilt <= 0.0 && self.max_heave <= 0.0 {
            return (0.0, 0.0, 0.0);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ 0xB0D1 ^ ((index as u64) << 16));
        let tilt = self.max_tilt.max(1e-9);
        let heave = self.max_heave.max(1e-9);
        (
            rng.random_range(-tilt..tilt) * 0.6,
            rng.random_range(-tilt..tilt),
            rng.random_range(-heave..heave),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid_mean(f: impl Fn([f64; 2]) -> f32) -> f32 {
        let mut sum = 0.0;
        for i in 0..200 {
            for j in 0..200 {
                sum += f([i as f64 * 0.37, j as f64 * 0.41]);
            }
        }
        sum / 40_000.0
    }

    #[test]
    fn the_plain_look_changes_nothing() {
        let a = Appearance::PLAIN;
        for p in [[0.0, 0.0], [3.7, -12.1], [55.5, 8.25]] {
            assert_eq!(a.light_at(p, 0.7), 1.0);
            assert_eq!(a.asphalt_at(p), 1.0);
            assert_eq!(a.paint_at(p), 1.0);
        }
        assert_eq!(a.body_jitter(5), (0.0, 0.0, 0.0));
    }

    #[test]
    fn shadows_cover_about_the_drawn_fraction() {
        for cover in [0.15f32, 0.3, 0.45] {
            let a = Appearance {
                shadow_cover: cover,
                shadow_light: 0.0,
                seed: 7,
                ..Appearance::PLAIN
            };
            let shaded = 1.0 - grid_mean(|p| a.light_at(p, 0.3));
            assert!(
                (shaded - cover).abs() < 0.15,
                "cover {cover}: {shaded} of the ground in shadow"
            );
        }
    }

    #[test]
    fn draws_differ_between_drives_and_repeat_for_one() {
        assert_eq!(Appearance::random(3), Appearance::random(3));
        let looks: Vec<Appearance> = (0..20).map(Appearance::random).collect();
        assert!(
            looks.iter().any(|a| a.paint_tint[2] < 0.5),
            "no yellow paint"
        );
        assert!(looks.iter().any(|a| a.ambient > 0.8), "no overcast drive");
        assert!(
            looks.iter().any(|a| a.shadow_cover > 0.2),
            "no shaded drive"
        );
        let a = Appearance::random(11);
        let (roll, pitch, heave) = a.body_jitter(4);
        assert!(roll.abs() <= a.max_tilt && pitch.abs() <= a.max_tilt);
        assert!(heave.abs() <= a.max_heave);
        assert_eq!(a.body_jitter(4), (roll, pitch, heave));
    }

    #[test]
    fn cracks_and_worn_paint_darken_only_part_of_the_surface() {
        let a = Appearance {
            cracks: 1.0,
            paint_wear: 0.8,
            seed: 2,
            ..Appearance::PLAIN
        };
        let cracked = grid_mean(|p| f32::from(a.asphalt_at(p) < 1.0));
        assert!(cracked > 0.01 && cracked < 0.2, "{cracked}");
        let paint = grid_mean(|p| a.paint_at(p));
        assert!(paint > 0.3 && paint < 0.9, "{paint}");
    }
}
