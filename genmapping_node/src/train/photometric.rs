//! Photometric augmentation of the camera images before IPM: what a real camera does to a
//! scene that the renderer does not (exposure, contrast, gamma, colour cast, lens and motion
//! blur, sensor noise, JPEG compression), drawn per camera so that the IPM image shows the seams
//! between cameras that real rigs show.

use rand::Rng;

/// One camera's draw of the photometric augmentation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Photometric {
    /// Overall gain.
    pub gain: f32,
    /// Contrast about the image's mean grey (1: unchanged).
    pub contrast: f32,
    /// Exponent on [0, 1] values (1: unchanged).
    pub gamma: f32,
    /// Saturation (0: grey, 1: unchanged).
    pub saturation: f32,
    /// Per-channel gains (white balance).
    pub white_balance: [f32; 3],
    /// Radius of the box blur, applied twice (≈ a Gaussian); 0: none.
    pub blur: usize,
    /// Horizontal motion-blur length in pixels; 0 or 1: none.
    pub motion: usize,
    /// Standard deviation of the additive sensor noise (of 255).
    pub noise: f32,
    /// JPEG quality to re-encode at; `None`: not re-encoded.
    pub jpeg_quality: Option<u8>,
}

impl Photometric {
    /// No change.
    pub const NONE: Self = Self {
        gain: 1.0,
        contrast: 1.0,
        gamma: 1.0,
        saturation: 1.0,
        white_balance: [1.0; 3],
        blur: 0,
        motion: 0,
        noise: 0.0,
        jpeg_quality: None,
    };

    /// A random draw; ranges wide enough to cover dusk, glare and cheap optics.
    pub fn random(rng: &mut impl Rng) -> Self {
        Self {
            gain: rng.random_range(0.6..1.4),
            contrast: rng.random_range(0.6..1.3),
            gamma: rng.random_range(0.7..1.5),
            saturation: rng.random_range(0.3..1.3),
            white_balance: [
                rng.random_range(0.88..1.12),
                1.0,
                rng.random_range(0.88..1.12),
            ],
            blur: if rng.random_bool(0.5) {
                rng.random_range(1..=2)
            } else {
                0
            },
            motion: if rng.random_bool(0.25) {
                rng.random_range(2..=6)
            } else {
                0
            },
            noise: rng.random_range(0.0..8.0),
            jpeg_quality: rng.random_bool(0.5).then(|| rng.random_range(30..=90)),
        }
    }

    /// Applies the draw to an RGB8 image of `width` × `height` in place; `seed` draws the noise.
    pub fn apply(&self, rgb: &mut [u8], width: usize, height: usize, seed: u64) {
        if rgb.len() != width * height * 3 || rgb.is_empty() {
            return;
        }
        let mut lum_sum = 0.0f64;
        for px in rgb.chunks_exact(3) {
            lum_sum +=
                f64::from(px[0]) * 0.299 + f64::from(px[1]) * 0.587 + f64::from(px[2]) * 0.114;
        }
        let mean = (lum_sum / (width * height) as f64 / 255.0) as f32;
        let mut table = [[0u8; 256]; 3];
        for (c, t) in table.iter_mut().enumerate() {
            for (v, o) in t.iter_mut().enumerate() {
                let x = v as f32 / 255.0 * self.gain * self.white_balance[c];
                let x = (mean + (x - mean) * self.contrast).clamp(0.0, 1.0);
                *o = (x.powf(self.gamma) * 255.0 + 0.5) as u8;
            }
        }
        for px in rgb.chunks_exact_mut(3) {
            let y = 0.299 * f32::from(px[0]) + 0.587 * f32::from(px[1]) + 0.114 * f32::from(px[2]);
            for c in 0..3 {
                let v = if self.saturation == 1.0 {
                    px[c]
                } else {
                    (y + (f32::from(px[c]) - y) * self.saturation + 0.5).clamp(0.0, 255.0) as u8
                };
                px[c] = table[c][usize::from(v)];
            }
        }
        if self.blur > 0 {
            for _ in 0..2 {
                box_blur(rgb, width, height, self.blur, self.blur);
            }
        }
        if self.motion > 1 {
            box_blur(rgb, width, height, self.motion / 2, 0);
        }
        if self.noise > 0.0 {
            let mut state = seed | 1;
            for v in rgb.iter_mut() {
                // xorshift: cheap, and the sum of two uniforms is close enough to Gaussian.
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let a = (state & 0xFFFF) as f32 / 65535.0;
                let b = ((state >> 16) & 0xFFFF) as f32 / 65535.0;
                let n = (a + b - 1.0) * self.noise * 2.45;
                *v = (f32::from(*v) + n).clamp(0.0, 255.0) as u8;
            }
        }
        if let Some(q) = self.jpeg_quality {
            jpeg_round_trip(rgb, width, height, q);
        }
    }
}

/// A box blur of radius `rx` along rows and `ry` along columns, in place.
fn box_blur(rgb: &mut [u8], width: usize, height: usize, rx: usize, ry: usize) {
    let mut line = Vec::new();
    if rx > 0 {
        for row in rgb.chunks_exact_mut(width * 3) {
            line.clear();
            line.extend_from_slice(row);
            for x in 0..width {
                let (a, b) = (x.saturating_sub(rx), (x + rx).min(width - 1));
                for c in 0..3 {
                    let sum: u32 = (a..=b).map(|k| u32::from(line[k * 3 + c])).sum();
                    row[x * 3 + c] = (sum / (b - a + 1) as u32) as u8;
                }
            }
        }
    }
    if ry > 0 {
        let mut col = vec![0u8; height * 3];
        for x in 0..width {
            for y in 0..height {
                col[y * 3..y * 3 + 3]
                    .copy_from_slice(&rgb[(y * width + x) * 3..(y * width + x) * 3 + 3]);
            }
            for y in 0..height {
                let (a, b) = (y.saturating_sub(ry), (y + ry).min(height - 1));
                for c in 0..3 {
                    let sum: u32 = (a..=b).map(|k| u32::from(col[k * 3 + c])).sum();
                    rgb[(y * width + x) * 3 + c] = (sum / (b - a + 1) as u32) as u8;
                }
            }
        }
    }
}

/// Encodes the image as JPEG at `quality` and decodes it back, keeping its block artefacts; a
/// failure leaves the image as it was (the augmentation is optional, the sample is not).
fn jpeg_round_trip(rgb: &mut [u8], width: usize, height: usize, quality: u8) {
    let (Ok(w), Ok(h)) = (u32::try_from(width), u32::try_from(height)) else {
        return;
    };
    let mut buf = Vec::new();
    let enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut buf, quality);
    if image::ImageEncoder::write_image(enc, rgb, w, h, image::ExtendedColorType::Rgb8).is_err() {
        return;
    }
    if let Ok(img) = image::load_from_memory_with_format(&buf, image::ImageFormat::Jpeg) {
        let out = img.to_rgb8();
        if out.len() == rgb.len() {
            rgb.copy_from_slice(&out);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A grey image with a white vertical line (a lane marking) at column 20.
    fn marking() -> (Vec<u8>, usize, usize) {
        let (w, h) = (48, 32);
        let mut rgb = vec![90u8; w * h * 3];
        for y in 0..h {
            for c in 0..3 {
                rgb[(y * w + 20) * 3 + c] = 230;
            }
        }
        (rgb, w, h)
    }

    #[test]
    fn no_augmentation_leaves_the_image_alone() {
        let (mut rgb, w, h) = marking();
        let before = rgb.clone();
        Photometric::NONE.apply(&mut rgb, w, h, 1);
        assert_eq!(rgb, before);
    }

    #[test]
    fn gain_and_gamma_move_the_tones_as_drawn() {
        let (mut rgb, w, h) = marking();
        let p = Photometric {
            gain: 0.5,
            ..Photometric::NONE
        };
        p.apply(&mut rgb, w, h, 1);
        assert_eq!(rgb[0], 45);
        assert_eq!(rgb[20 * 3], 115);
    }

    #[test]
    fn blur_spreads_a_line_and_keeps_its_place() {
        let (mut rgb, w, h) = marking();
        let p = Photometric {
            blur: 2,
            ..Photometric::NONE
        };
        p.apply(&mut rgb, w, h, 1);
        let row: Vec<u8> = (0..w).map(|x| rgb[(10 * w + x) * 3]).collect();
        let peak = (0..w).max_by_key(|&x| row[x]).unwrap_or(0);
        assert_eq!(peak, 20);
        assert!(row[20] < 230 && row[22] > 90 && row[18] > 90, "{row:?}");
        assert_eq!(row[5], 90);
    }

    #[test]
    fn random_draws_keep_a_marking_brighter_than_the_road() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for k in 0..20 {
            let (mut rgb, w, h) = marking();
            let p = Photometric::random(&mut rng);
            p.apply(&mut rgb, w, h, k);
            let lum = |x: usize| -> f32 {
                (0..h)
                    .map(|y| f32::from(rgb[(y * w + x) * 3 + 1]))
                    .sum::<f32>()
                    / h as f32
            };
            assert!(lum(20) > lum(5) + 10.0, "draw {k}: {p:?}");
        }
    }
}
