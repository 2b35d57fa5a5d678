//! JPEG decoding at the DCT scales the node picks (`ipm.decode_pixels_per_cell`): a real
//! OpenLane front-camera frame (1920×1280, the committed test frame) and a 1600×900 crop of it
//! re-encoded at quality 90, the nuScenes cameras' size, each decoded at 1/8, 1/4, 1/2 and 1.

use std::hint::black_box;
use std::path::Path;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use genmapping::frontend::image::{MAX_IMAGE_PIXELS, decode_compressed_at_least};
use genmapping_msgs::sensor_msgs::CompressedImage;

const OPENLANE_FRAME: &str = "tests/data/openlane/images/segment-10203656353524179475_7625_000_7645_000_with_camera_labels/152268801497018700.jpg";

fn message(data: Vec<u8>) -> CompressedImage {
    CompressedImage {
        header: Default::default(),
        format: "jpeg".into(),
        data,
    }
}

fn decode(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(OPENLANE_FRAME);
    let openlane = std::fs::read(&path).expect("the committed OpenLane frame");
    let full = image::load_from_memory(&openlane)
        .expect("a JPEG")
        .to_rgb8();
    let crop = image::imageops::crop_imm(&full, 160, 190, 1600, 900).to_image();
    let mut nuscenes_size = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut nuscenes_size, 90)
        .encode_image(&crop)
        .expect("encoding the crop");
    let mut g = c.benchmark_group("decode");
    g.sample_size(30);
    for (name, msg, width) in [
        ("openlane_1920x1280", message(openlane), 1920u32),
        ("nuscenes_size_1600x900", message(nuscenes_size), 1600),
    ] {
        for denom in [8u32, 4, 2, 1] {
            let min_width = width / denom;
            let rgb = decode_compressed_at_least(&msg, Some(min_width), MAX_IMAGE_PIXELS)
                .expect("decodes");
            assert_eq!(rgb.width, min_width, "{name} at 1/{denom}");
            g.bench_with_input(
                BenchmarkId::new(name, format!("1_{denom}")),
                &min_width,
                |b, &w| {
                    b.iter(|| {
                        decode_compressed_at_least(black_box(&msg), Some(w), MAX_IMAGE_PIXELS)
                            .map(|r| r.data.len())
                    })
                },
            );
        }
    }
    g.finish();
}

criterion_group!(benches, decode);
criterion_main!(benches);
