//! Image corruptions after nuScenes-C (paper §IV-H), per camera image, seeded and deterministic.
//!
//! | kind | easy | hard |
//! | --- | --- | --- |
//! | `brightness` | gain ×1.35 or ÷1.35 (direction per camera) | ×2.0 or ÷2.0 |
//! | `camera_crash` | 1 camera black for the whole clip | 3 cameras black |
//! | `frame_lost` | each camera black with p = 0.2 per frame | p = 0.5 |
//! | `fog` | haze `I·e^(−βd) + A(1 − e^(−βd))`, β = 0.02 /m (visibility ≈ 150 m), A = 0.8 | β = 0.08 /m (≈ 37 m) |
//! | `snow` | 300 flakes per megapixel, radius ≤ 0.2 % of the width, contrast ×0.85 | 1500 flakes, radius ≤ 0.35 %, contrast ×0.65 |
//! | `motion_blur` | linear box kernel 1.5 % of the width, random angle | 4 % |
//! | `color_quant` | 16 levels per channel | 4 levels |
//!
//! Random choices come from a hash of (seed, frame, camera) that is the same at both levels, so
//! the hard level drops a superset of the cameras and frames the easy level drops.

use std::fmt;
use std::str::FromStr;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::SimError;

/// The corruption families.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CorruptionKind {
    /// Gain up or down.
    Brightness,
    /// Cameras black for the whole clip.
    CameraCrash,
    /// Depth-dependent haze.
    Fog,
    /// Cameras black for random frames.
    FrameLost,
    /// Few colour levels.
    ColorQuant,
    /// Flakes and low contrast.
    Snow,
    /// Linear motion blur.
    MotionBlur,
}

/// Every kind, in documentation order.
pub const ALL_KINDS: [CorruptionKind; 7] = [
    CorruptionKind::Brightness,
    CorruptionKind::CameraCrash,
    CorruptionKind::Fog,
    CorruptionKind::FrameLost,
    CorruptionKind::ColorQuant,
    CorruptionKind::Snow,
    CorruptionKind::MotionBlur,
];

/// How strong a corruption is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Severity {
    /// The milder level.
    Easy,
    /// The stronger level.
    Hard,
}

/// One corruption at one level, e.g. `fog:hard`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Corruption {
    /// Family.
    pub kind: CorruptionKind,
    /// Level.
    pub severity: Severity,
}

impl CorruptionKind {
    /// The name used on the command line and in manifests.
    pub fn name(self) -> &'static str {
        match self {
            Self::Brightness => "brightness",
            Self::CameraCrash => "camera_crash",
            Self::Fog => "fog",
            Self::FrameLost => "frame_lost",
            Self::ColorQuant => "color_quant",
            Self::Snow => "snow",
            Self::MotionBlur => "motion_blur",
        }
    }
}

impl fmt::Display for Corruption {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let level = match self.severity {
            Severity::Easy => "easy",
            Severity::Hard => "hard",
        };
        write!(f, "{}:{level}", self.kind.name())
    }
}

impl FromStr for Corruption {
    type Err = SimError;

    /// Parses `NAME:LEVEL` (names as in the table, case-insensitive, `-` or `_`; level easy|hard).
    fn from_str(s: &str) -> Result<Self, SimError> {
        let bad = |reason: &str| SimError::BadArgument(format!("corruption {s:?}: {reason}"));
        let (name, level) = s
            .split_once(':')
            .ok_or_else(|| bad("expected NAME:LEVEL"))?;
        let norm = name.to_ascii_lowercase().replace('-', "_");
        let kind = ALL_KINDS
            .iter()
            .copied()
            .find(|k| k.name() == norm || k.name().replace('_', "") == norm)
            .ok_or_else(|| bad("unknown name (brightness, camera_crash, fog, frame_lost, color_quant, snow, motion_blur)"))?;
        let severity = match level.to_ascii_lowercase().as_str() {
            "easy" => Severity::Easy,
            "hard" => Severity::Hard,
            _ => return Err(bad("level must be easy or hard")),
        };
        Ok(Self { kind, severity })
    }
}

/// Where an image sits in a clip, for the seeded choices.
#[derive(Debug, Clone, Copy)]
pub struct CorruptionContext {
    /// Dataset seed.
    pub seed: u64,
    /// Frame index.
    pub frame: usize,
    /// Camera index in the rig.
    pub camera: usize,
    /// Number of cameras in the rig.
    pub cameras: usize,
}

fn mix(a: u64, b: u64, c: u64) -> u64 {
    let mut h = a ^ b.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ c.wrapping_mul(0xD1B5_4A32_D192_ED03);
    h ^= h >> 31;
    h = h.wrapping_mul(0x94D0_49BB_1331_11EB);
    h ^ (h >> 29)
}

fn unit(h: u64) -> f64 {
    (h >> 11) as f64 / (1u64 << 53) as f64
}

impl Corruption {
    /// Whether camera `ctx.camera` is blacked out in this frame (CameraCrash / FrameLost).
    pub fn drops(&self, ctx: &CorruptionContext) -> bool {
        let hard = self.severity == Severity::Hard;
        match self.kind {
            CorruptionKind::CameraCrash => {
                // Rank cameras by a per-clip hash; the first n crash.
                let n = if hard { 3 } else { 1 }.min(ctx.cameras);
                let key = |c: usize| mix(ctx.seed, 0xC4A5, c as u64);
                let mine = key(ctx.camera);
                (0..ctx.cameras).filter(|&c| key(c) < mine).count() < n
            }
            CorruptionKind::FrameLost => {
                let p = if hard { 0.5 } else { 0.2 };
                unit(mix(ctx.seed ^ 0xF1057, ctx.frame as u64, ctx.camera as u64)) < p
            }
            _ => false,
        }
    }

    /// Applies the corruption to one RGB8 image in place; `depth` (metres per pixel) drives fog.
    pub fn apply(
        &self,
        rgb: &mut [u8],
        width: usize,
        height: usize,
        depth: Option<&[f32]>,
        ctx: &CorruptionContext,
    ) {
        let hard = self.severity == Severity::Hard;
        let h = mix(ctx.seed, ctx.frame as u64, ctx.camera as u64);
        match self.kind {
            CorruptionKind::CameraCrash | CorruptionKind::FrameLost => {
                if self.drops(ctx) {
                    rgb.fill(0);
                }
            }
            CorruptionKind::Brightness => brightness(rgb, hard, ctx),
            CorruptionKind::ColorQuant => color_quant(rgb, hard),
            CorruptionKind::Fog => fog(rgb, depth, hard),
            CorruptionKind::Snow => snow(rgb, width, height, hard, h),
            CorruptionKind::MotionBlur => motion_blur(rgb, width, height, hard, h),
        }
    }
}

/// Brightens or darkens the whole image, the direction drawn per camera.
fn brightness(rgb: &mut [u8], hard: bool, ctx: &CorruptionContext) {
    let g: f32 = if hard { 2.0 } else { 1.35 };
    let g = if unit(mix(ctx.seed, 0xB41, ctx.camera as u64)) < 0.5 {
        g
    } else {
        1.0 / g
    };
    for p in rgb.iter_mut() {
        *p = (*p as f32 * g).round().clamp(0.0, 255.0) as u8;
    }
}

/// Quantises every channel to a few levels.
fn color_quant(rgb: &mut [u8], hard: bool) {
    let levels: f32 = if hard { 4.0 } else { 16.0 };
    let step = 255.0 / (levels - 1.0);
    for p in rgb.iter_mut() {
        *p = ((*p as f32 / step).round() * step).round() as u8;
    }
}

/// Blends towards a grey airlight by transmission through fog of the pixel's depth.
fn fog(rgb: &mut [u8], depth: Option<&[f32]>, hard: bool) {
    let beta: f32 = if hard { 0.08 } else { 0.02 };
    let a = 0.8 * 255.0;
    for (i, px) in rgb.chunks_exact_mut(3).enumerate() {
        let d = depth
            .and_then(|d| d.get(i))
            .copied()
            .unwrap_or(f32::INFINITY);
        let tr = if d.is_finite() {
            (-beta * d).exp()
        } else {
            0.0
        };
        for c in px {
            *c = (*c as f32 * tr + a * (1.0 - tr)).round().clamp(0.0, 255.0) as u8;
        }
    }
}

/// Lowers the contrast and scatters snowflakes drawn from `h`.
fn snow(rgb: &mut [u8], width: usize, height: usize, hard: bool, h: u64) {
    let (density, rmax, contrast) = if hard {
        (1500.0, 0.0035, 0.65)
    } else {
        (300.0, 0.002, 0.85)
    };
    let grey = 0.8 * 255.0 * (1.0 - contrast);
    for p in rgb.iter_mut() {
        *p = (*p as f32 * contrast + grey).round().clamp(0.0, 255.0) as u8;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(h ^ 0x5404);
    let n = (density * (width * height) as f64 / 1e6).round() as usize;
    let rmax = (rmax * width as f64).max(1.0);
    for _ in 0..n {
        let cx: f64 = rng.random_range(0.0..width as f64);
        let cy: f64 = rng.random_range(0.0..height as f64);
        let r: f64 = rng.random_range(0.5..rmax);
        let alpha: f32 = rng.random_range(0.6..0.95);
        let (x0, x1) = (
            (cx - r).floor().max(0.0) as usize,
            ((cx + r).ceil() as usize).min(width),
        );
        let (y0, y1) = (
            (cy - r).floor().max(0.0) as usize,
            ((cy + r).ceil() as usize).min(height),
        );
        for y in y0..y1 {
            for x in x0..x1 {
                let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
                if dx * dx + dy * dy <= r * r {
                    for c in &mut rgb[(y * width + x) * 3..(y * width + x) * 3 + 3] {
                        *c = (*c as f32 * (1.0 - alpha) + 250.0 * alpha).round() as u8;
                    }
                }
            }
        }
    }
}

/// Smears the image along a line whose angle is drawn from `h`.
fn motion_blur(rgb: &mut [u8], width: usize, height: usize, hard: bool, h: u64) {
    let len = ((if hard { 0.04 } else { 0.015 }) * width as f64)
        .round()
        .max(3.0) as i64;
    let ang = unit(h) * std::f64::consts::PI;
    let (dx, dy) = (ang.cos(), ang.sin());
    let src = rgb.to_vec();
    use rayon::prelude::*;
    rgb.par_chunks_mut(width * 3)
        .enumerate()
        .for_each(|(y, row)| {
            for x in 0..width {
                let mut acc = [0u32; 3];
                let mut n = 0u32;
                for k in 0..len {
                    let t = k as f64 - (len - 1) as f64 / 2.0;
                    let sx = (x as f64 + dx * t).round() as i64;
                    let sy = (y as f64 + dy * t).round() as i64;
                    if sx < 0 || sy < 0 || sx >= width as i64 || sy >= height as i64 {
                        continue;
                    }
                    let i = (sy as usize * width + sx as usize) * 3;
                    for c in 0..3 {
                        acc[c] += src[i + c] as u32;
                    }
                    n += 1;
                }
                for c in 0..3 {
                    if let Some(q) = (acc[c] + n / 2).checked_div(n) {
                        row[x * 3 + c] = q as u8;
                    }
                }
            }
        });
}
