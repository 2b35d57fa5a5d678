//! Camera messages → RGB8 pixels for IPM, with every malformed message rejected by reason.

use genmapping_msgs::sensor_msgs::{CompressedImage, Image};
use thiserror::Error;

/// Why an image message cannot be used.
#[derive(Debug, Error, PartialEq)]
pub enum ImageError {
    /// An encoding the node does not take.
    #[error("unsupported encoding {0:?} (rgb8, bgr8, rgba8, bgra8, mono8)")]
    Encoding(String),
    /// Zero width or height.
    #[error("empty image {0}×{1}")]
    Empty(u32, u32),
    /// `step` shorter than a row, or `data` shorter than `step · height`.
    #[error(
        "step {step} / {len} data bytes do not hold {height} rows of {width} {bpp}-byte pixels"
    )]
    Size {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// Row stride, bytes.
        step: u32,
        /// Bytes per pixel of the encoding.
        bpp: u32,
        /// Bytes present.
        len: usize,
    },
    /// More pixels than any camera the node maps from (checked from the header, before the
    /// decoder allocates).
    #[error("image {width}×{height} has more than the {max} pixels accepted")]
    TooLarge {
        /// Width, pixels.
        width: u64,
        /// Height, pixels.
        height: u64,
        /// The cap, pixels.
        max: u64,
    },
    /// A compressed image that is not a decodable JPEG or PNG.
    #[error("cannot decode the compressed image ({format:?}): {reason}")]
    Compressed {
        /// The message's `format` field.
        format: String,
        /// The decoder's reason.
        reason: String,
    },
}

/// Most pixels a camera image may have by default (8192 × 8192, parameter
/// `limits.max_image_pixels`): far above any automotive camera, far below what a crafted
/// header can declare (a 200-byte JPEG can claim 65535 × 65535, whose decode buffers need
/// gigabytes).
pub const MAX_IMAGE_PIXELS: u64 = 8192 * 8192;

/// Refuses a declared size above `max` pixels.
fn check_pixels(width: u64, height: u64, max: u64) -> Result<(), ImageError> {
    if width.saturating_mul(height) > max {
        return Err(ImageError::TooLarge { width, height, max });
    }
    Ok(())
}

/// An owned RGB8 image, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Rgb {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `height · width · 3` bytes.
    pub data: Vec<u8>,
}

/// Converts a `sensor_msgs/Image` (rgb8, bgr8, rgba8, bgra8, mono8; any `step` ≥ a row) to RGB8.
pub fn decode_image(msg: &Image, max_pixels: u64) -> Result<Rgb, ImageError> {
    let (w, h) = (msg.width, msg.height);
    if w == 0 || h == 0 {
        return Err(ImageError::Empty(w, h));
    }
    check_pixels(u64::from(w), u64::from(h), max_pixels)?;
    // (bytes per pixel, index of R, G, B within a pixel)
    let (bpp, idx): (u32, [usize; 3]) = match msg.encoding.as_str() {
        "rgb8" => (3, [0, 1, 2]),
        "bgr8" => (3, [2, 1, 0]),
        "rgba8" => (4, [0, 1, 2]),
        "bgra8" => (4, [2, 1, 0]),
        "mono8" | "8UC1" => (1, [0, 0, 0]),
        other => return Err(ImageError::Encoding(other.to_string())),
    };
    let row = u64::from(w) * u64::from(bpp);
    let need = u64::from(msg.step) * u64::from(h - 1) + row;
    if u64::from(msg.step) < row || (msg.data.len() as u64) < need {
        return Err(ImageError::Size {
            width: w,
            height: h,
            step: msg.step,
            bpp,
            len: msg.data.len(),
        });
    }
    let (w, h, step, bpp) = (w as usize, h as usize, msg.step as usize, bpp as usize);
    let mut data = Vec::with_capacity(w * h * 3);
    for r in 0..h {
        let line = &msg.data[r * step..r * step + w * bpp];
        if bpp == 3 && idx == [0, 1, 2] {
            data.extend_from_slice(line);
            continue;
        }
        for px in line.chunks_exact(bpp) {
            data.extend_from_slice(&[px[idx[0]], px[idx[1]], px[idx[2]]]);
        }
    }
    Ok(Rgb {
        width: w as u32,
        height: h as u32,
        data,
    })
}

/// Decodes a `sensor_msgs/CompressedImage` like [`decode_compressed`], but a JPEG at the
/// smallest DCT scale (1/8, 1/4, 1/2 or 1) that still gives at least `min_width` columns:
/// inverse transforms of an eighth of the coefficients cost far less than a full decode and a
/// resize, and the calibration follows the decoded size.
pub fn decode_compressed_at_least(
    msg: &CompressedImage,
    min_width: Option<u32>,
    max_pixels: u64,
) -> Result<Rgb, ImageError> {
    let Some(min_width) = min_width else {
        return decode_compressed(msg, max_pixels);
    };
    let bad = |reason: String| ImageError::Compressed {
        format: msg.format.clone(),
        reason,
    };
    if image::guess_format(&msg.data).ok() != Some(image::ImageFormat::Jpeg) {
        return decode_compressed(msg, max_pixels);
    }
    // jpeg-decoder is fuzzed, but a decoder panic must still not take the node down.
    let decoded = std::panic::catch_unwind(|| {
        let mut d = jpeg_decoder::Decoder::new(msg.data.as_slice());
        d.read_info()?;
        let (full, full_h) = d.info().map_or((0, 0), |i| (i.width, i.height));
        // The decoder sizes its buffers by the declared frame, whatever the scale.
        if u64::from(full) * u64::from(full_h) > max_pixels {
            return Ok(Err((u64::from(full), u64::from(full_h))));
        }
        // The decoder takes the smallest scale meeting either axis: an unreachable height
        // leaves the decision to the width.
        let want = min_width.clamp(1, u32::from(full.max(1))) as u16;
        d.scale(want, u16::MAX)?;
        let pixels = d.decode()?;
        Ok::<_, jpeg_decoder::Error>(Ok((pixels, d.info())))
    })
    .map_err(|_| bad("the JPEG decoder panicked".into()))?
    .map_err(|e| bad(e.to_string()))?;
    let (pixels, info) = match decoded {
        Ok(done) => done,
        Err((width, height)) => {
            return Err(ImageError::TooLarge {
                width,
                height,
                max: max_pixels,
            });
        }
    };
    let info = info.ok_or_else(|| bad("no frame header".into()))?;
    let (w, h) = (u32::from(info.width), u32::from(info.height));
    if w == 0 || h == 0 {
        return Err(ImageError::Empty(w, h));
    }
    let n = (w * h) as usize;
    let data = match info.pixel_format {
        jpeg_decoder::PixelFormat::RGB24 => pixels,
        jpeg_decoder::PixelFormat::L8 => pixels.iter().flat_map(|&v| [v, v, v]).collect(),
        // Big-endian 16-bit luminance: the high byte.
        jpeg_decoder::PixelFormat::L16 => pixels
            .chunks_exact(2)
            .flat_map(|v| [v[0], v[0], v[0]])
            .collect(),
        // Adobe CMYK JPEGs store the inks inverted; what RGB the print means is out of scope.
        jpeg_decoder::PixelFormat::CMYK32 => pixels
            .chunks_exact(4)
            .flat_map(|p| {
                let k = u16::from(p[3]);
                [p[0], p[1], p[2]].map(|c| (u16::from(c) * k / 255) as u8)
            })
            .collect(),
    };
    if data.len() != n * 3 {
        return Err(bad(format!(
            "decoded {} bytes for {w}×{h} RGB pixels",
            data.len()
        )));
    }
    Ok(Rgb {
        width: w,
        height: h,
        data,
    })
}

/// Decodes a `sensor_msgs/CompressedImage` (JPEG or PNG, by content) to RGB8.
pub fn decode_compressed(msg: &CompressedImage, max_pixels: u64) -> Result<Rgb, ImageError> {
    let bad = |reason: String| ImageError::Compressed {
        format: msg.format.clone(),
        reason,
    };
    let format = image::guess_format(&msg.data).map_err(|e| bad(e.to_string()))?;
    if !matches!(format, image::ImageFormat::Jpeg | image::ImageFormat::Png) {
        return Err(bad(format!("{format:?} is neither JPEG nor PNG")));
    }
    // One parse of the header: its size is checked before anything is decoded.
    let mut reader =
        image::ImageReader::with_format(std::io::Cursor::new(msg.data.as_slice()), format);
    reader.no_limits();
    let mut decoder = reader.into_decoder().map_err(|e| bad(e.to_string()))?;
    let (w, h) = image::ImageDecoder::dimensions(&decoder);
    check_pixels(u64::from(w), u64::from(h), max_pixels)?;
    let mut limits = image::Limits::no_limits();
    // RGBA16 of the largest image accepted, the widest buffer a PNG decode makes.
    limits.max_alloc = Some(max_pixels.saturating_mul(8));
    image::ImageDecoder::set_limits(&mut decoder, limits).map_err(|e| bad(e.to_string()))?;
    let img = image::DynamicImage::from_decoder(decoder)
        .map_err(|e| bad(e.to_string()))?
        .to_rgb8();
    Ok(Rgb {
        width: img.width(),
        height: img.height(),
        data: img.into_raw(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn jpeg(w: u32, h: u32, rgb: [u8; 3]) -> CompressedImage {
        let img = image::RgbImage::from_pixel(w, h, image::Rgb(rgb));
        let mut bytes = Vec::new();
        img.write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Jpeg,
        )
        .unwrap();
        CompressedImage {
            format: "jpeg".into(),
            data: bytes,
            ..Default::default()
        }
    }

    /// `msg` with its JPEG frame header (SOF0/SOF2) declaring `w` × `h`.
    fn claiming(mut msg: CompressedImage, w: u16, h: u16) -> CompressedImage {
        let d = &mut msg.data;
        let at = (0..d.len() - 1)
            .find(|&i| d[i] == 0xFF && (d[i + 1] == 0xC0 || d[i + 1] == 0xC2))
            .unwrap();
        // FF Cx, length (2), precision (1), height (2), width (2).
        d[at + 5..at + 7].copy_from_slice(&h.to_be_bytes());
        d[at + 7..at + 9].copy_from_slice(&w.to_be_bytes());
        msg
    }

    #[test]
    fn a_jpeg_declaring_65535_squared_pixels_is_refused_from_its_header() {
        let msg = claiming(jpeg(16, 16, [90, 90, 90]), 65535, 65535);
        for r in [
            decode_compressed(&msg, MAX_IMAGE_PIXELS),
            decode_compressed_at_least(&msg, Some(200), MAX_IMAGE_PIXELS),
        ] {
            assert_eq!(
                r.unwrap_err(),
                ImageError::TooLarge {
                    width: 65535,
                    height: 65535,
                    max: MAX_IMAGE_PIXELS
                }
            );
        }
        let raw = Image {
            width: 100_000,
            height: 100_000,
            encoding: "mono8".into(),
            step: 100_000,
            ..Default::default()
        };
        assert!(matches!(
            decode_image(&raw, MAX_IMAGE_PIXELS),
            Err(ImageError::TooLarge { .. })
        ));
    }

    #[test]
    fn jpegs_decode_at_the_smallest_scale_that_is_wide_enough() {
        let msg = jpeg(64, 32, [200, 40, 90]);
        for (min, want) in [
            (None, 64),
            (Some(8), 8),
            (Some(9), 16),
            (Some(16), 16),
            (Some(17), 32),
            (Some(40), 64),
            (Some(500), 64),
        ] {
            let rgb = decode_compressed_at_least(&msg, min, MAX_IMAGE_PIXELS).unwrap();
            assert_eq!(
                (rgb.width, rgb.height),
                (want, want / 2),
                "min width {min:?}"
            );
            assert_eq!(rgb.data.len(), (want * want / 2 * 3) as usize);
            // A flat colour stays that colour at every scale (JPEG rounding aside).
            let mean = |c: usize| {
                rgb.data
                    .iter()
                    .skip(c)
                    .step_by(3)
                    .map(|&v| f64::from(v))
                    .sum::<f64>()
                    / f64::from(rgb.width * rgb.height)
            };
            for (c, v) in [200.0, 40.0, 90.0].into_iter().enumerate() {
                assert!((mean(c) - v).abs() < 6.0, "channel {c}: {} vs {v}", mean(c));
            }
        }
        let mut broken = msg.clone();
        broken.data.truncate(40);
        assert!(matches!(
            decode_compressed_at_least(&broken, Some(16), MAX_IMAGE_PIXELS),
            Err(ImageError::Compressed { .. })
        ));
    }

    fn msg(encoding: &str, w: u32, h: u32, step: u32, data: Vec<u8>) -> Image {
        Image {
            encoding: encoding.into(),
            width: w,
            height: h,
            step,
            data,
            ..Default::default()
        }
    }

    #[test]
    fn every_encoding_becomes_rgb() {
        let rgb = decode_image(
            &msg("rgb8", 2, 1, 6, vec![1, 2, 3, 4, 5, 6]),
            MAX_IMAGE_PIXELS,
        )
        .unwrap();
        assert_eq!(rgb.data, [1, 2, 3, 4, 5, 6]);
        let bgr = decode_image(
            &msg("bgr8", 2, 1, 6, vec![3, 2, 1, 6, 5, 4]),
            MAX_IMAGE_PIXELS,
        )
        .unwrap();
        assert_eq!(bgr.data, [1, 2, 3, 4, 5, 6]);
        let rgba =
            decode_image(&msg("rgba8", 1, 1, 4, vec![1, 2, 3, 255]), MAX_IMAGE_PIXELS).unwrap();
        assert_eq!(rgba.data, [1, 2, 3]);
        let bgra =
            decode_image(&msg("bgra8", 1, 1, 4, vec![3, 2, 1, 255]), MAX_IMAGE_PIXELS).unwrap();
        assert_eq!(bgra.data, [1, 2, 3]);
        let mono = decode_image(&msg("mono8", 2, 1, 2, vec![7, 9]), MAX_IMAGE_PIXELS).unwrap();
        assert_eq!(mono.data, [7, 7, 7, 9, 9, 9]);
        // Padded rows (step > width · bpp) are read row by row.
        let padded = decode_image(
            &msg("rgb8", 1, 2, 4, vec![1, 2, 3, 0, 4, 5, 6, 0]),
            MAX_IMAGE_PIXELS,
        )
        .unwrap();
        assert_eq!(padded.data, [1, 2, 3, 4, 5, 6]);
    }

    #[test]
    fn malformed_images_are_rejected_with_the_reason() {
        assert_eq!(
            decode_image(&msg("yuv422", 1, 1, 2, vec![0, 0]), MAX_IMAGE_PIXELS),
            Err(ImageError::Encoding("yuv422".into()))
        );
        assert_eq!(
            decode_image(&msg("rgb8", 0, 1, 0, vec![]), MAX_IMAGE_PIXELS),
            Err(ImageError::Empty(0, 1))
        );
        assert!(matches!(
            decode_image(&msg("rgb8", 2, 2, 6, vec![0; 11]), MAX_IMAGE_PIXELS),
            Err(ImageError::Size { .. })
        ));
        assert!(matches!(
            decode_image(&msg("rgb8", 2, 2, 5, vec![0; 12]), MAX_IMAGE_PIXELS),
            Err(ImageError::Size { .. })
        ));
        // A huge claimed size with little data is an error, not an allocation.
        assert!(
            decode_image(
                &msg("rgb8", 1 << 30, 1 << 30, u32::MAX, vec![0; 3]),
                MAX_IMAGE_PIXELS
            )
            .is_err()
        );
    }

    #[test]
    fn compressed_jpeg_and_png_decode_and_garbage_does_not() {
        let pixels: Vec<u8> = (0..16 * 8 * 3).map(|i| (i % 251) as u8).collect();
        let mut png = Vec::new();
        image::write_buffer_with_format(
            &mut std::io::Cursor::new(&mut png),
            &pixels,
            16,
            8,
            image::ExtendedColorType::Rgb8,
            image::ImageFormat::Png,
        )
        .unwrap();
        let m = CompressedImage {
            format: "png".into(),
            data: png,
            ..Default::default()
        };
        let out = decode_compressed(&m, MAX_IMAGE_PIXELS).unwrap();
        assert_eq!((out.width, out.height), (16, 8));
        assert_eq!(out.data, pixels);
        let garbage = CompressedImage {
            format: "jpeg".into(),
            data: vec![0xff, 0xd8, 0xff, 0x00, 1, 2, 3],
            ..Default::default()
        };
        let e = decode_compressed(&garbage, MAX_IMAGE_PIXELS).unwrap_err();
        assert!(e.to_string().contains("jpeg"), "{e}");
    }
}
