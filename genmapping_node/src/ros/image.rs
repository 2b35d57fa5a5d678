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
    /// A compressed image that is not a decodable JPEG or PNG.
    #[error("cannot decode the compressed image ({format:?}): {reason}")]
    Compressed {
        /// The message's `format` field.
        format: String,
        /// The decoder's reason.
        reason: String,
    },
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
pub fn decode_image(msg: &Image) -> Result<Rgb, ImageError> {
    let (w, h) = (msg.width, msg.height);
    if w == 0 || h == 0 {
        return Err(ImageError::Empty(w, h));
    }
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

/// Decodes a `sensor_msgs/CompressedImage` (JPEG or PNG, by content) to RGB8.
pub fn decode_compressed(msg: &CompressedImage) -> Result<Rgb, ImageError> {
    let bad = |reason: String| ImageError::Compressed {
        format: msg.format.clone(),
        reason,
    };
    let format = image::guess_format(&msg.data).map_err(|e| bad(e.to_string()))?;
    if !matches!(format, image::ImageFormat::Jpeg | image::ImageFormat::Png) {
        return Err(bad(format!("{format:?} is neither JPEG nor PNG")));
    }
    let img = image::load_from_memory_with_format(&msg.data, format)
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
        let rgb = decode_image(&msg("rgb8", 2, 1, 6, vec![1, 2, 3, 4, 5, 6])).unwrap();
        assert_eq!(rgb.data, [1, 2, 3, 4, 5, 6]);
        let bgr = decode_image(&msg("bgr8", 2, 1, 6, vec![3, 2, 1, 6, 5, 4])).unwrap();
        assert_eq!(bgr.data, [1, 2, 3, 4, 5, 6]);
        let rgba = decode_image(&msg("rgba8", 1, 1, 4, vec![1, 2, 3, 255])).unwrap();
        assert_eq!(rgba.data, [1, 2, 3]);
        let bgra = decode_image(&msg("bgra8", 1, 1, 4, vec![3, 2, 1, 255])).unwrap();
        assert_eq!(bgra.data, [1, 2, 3]);
        let mono = decode_image(&msg("mono8", 2, 1, 2, vec![7, 9])).unwrap();
        assert_eq!(mono.data, [7, 7, 7, 9, 9, 9]);
        // Padded rows (step > width · bpp) are read row by row.
        let padded = decode_image(&msg("rgb8", 1, 2, 4, vec![1, 2, 3, 0, 4, 5, 6, 0])).unwrap();
        assert_eq!(padded.data, [1, 2, 3, 4, 5, 6]);
    }

    #[test]
    fn malformed_images_are_rejected_with_the_reason() {
        assert_eq!(
            decode_image(&msg("yuv422", 1, 1, 2, vec![0, 0])),
            Err(ImageError::Encoding("yuv422".into()))
        );
        assert_eq!(
            decode_image(&msg("rgb8", 0, 1, 0, vec![])),
            Err(ImageError::Empty(0, 1))
        );
        assert!(matches!(
            decode_image(&msg("rgb8", 2, 2, 6, vec![0; 11])),
            Err(ImageError::Size { .. })
        ));
        assert!(matches!(
            decode_image(&msg("rgb8", 2, 2, 5, vec![0; 12])),
            Err(ImageError::Size { .. })
        ));
        // A huge claimed size with little data is an error, not an allocation.
        assert!(decode_image(&msg("rgb8", 1 << 30, 1 << 30, u32::MAX, vec![0; 3])).is_err());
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
        let out = decode_compressed(&m).unwrap();
        assert_eq!((out.width, out.height), (16, 8));
        assert_eq!(out.data, pixels);
        let garbage = CompressedImage {
            format: "jpeg".into(),
            data: vec![0xff, 0xd8, 0xff, 0x00, 1, 2, 3],
            ..Default::default()
        };
        let e = decode_compressed(&garbage).unwrap_err();
        assert!(e.to_string().contains("jpeg"), "{e}");
    }
}
