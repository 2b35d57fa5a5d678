//! IPM costs on the real nuScenes rig: building the look-up tables (target ≤ 20 ms) and applying
//! them to six 1600×900 images → the 400×200 IPM image (target ≤ 2 ms), plus feature IPM of
//! 64-channel maps at 1/8 of the image and grid resolution.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use genmapping::geometry::Rig;
use genmapping::grid::BevGrid;
use genmapping::ipm::{IpmLut, MapView, RgbView, render_plane};

fn nuscenes() -> Rig {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../params/rigs/nuscenes.yaml");
    Rig::load(&path).expect("bundled nuScenes rig")
}

/// A textured ground so the samples touch realistic, varying memory.
fn texture(x: f64, y: f64) -> [u8; 3] {
    let v = (((x * 7.3).sin() + (y * 5.1).cos()) * 60.0 + 128.0) as u8;
    [v, v.wrapping_add(17), v.wrapping_add(40)]
}

fn ipm(c: &mut Criterion) {
    let rig = nuscenes();
    let grid = BevGrid::default();
    let mut g = c.benchmark_group("ipm");
    g.sample_size(30);
    g.bench_function("lut_build_nuscenes_1600x900", |b| {
        b.iter(|| IpmLut::build(black_box(&rig), &grid, 0.0))
    });
    let lut = IpmLut::build(&rig, &grid, 0.0);
    let images: Vec<Vec<u8>> = rig
        .cameras
        .iter()
        .map(|cam| render_plane(cam, 0.0, [120, 160, 220], texture))
        .collect();
    let views: Vec<_> = images
        .iter()
        .map(|d| {
            Some(RgbView {
                width: 1600,
                height: 900,
                data: d,
            })
        })
        .collect();
    g.bench_function("apply_rgb_6x1600x900_to_400x200", |b| {
        b.iter(|| lut.apply_rgb(black_box(&views)).map(|i| i.rgb.len()))
    });
    let feat_rig = rig.resized(&[(200, 112); 6]).expect("resize");
    let coarse = grid.downsampled(8);
    let feat_lut = IpmLut::build(&feat_rig, &coarse, 0.0);
    let feats = vec![0.5f32; 64 * 200 * 112];
    let maps: Vec<_> = (0..6)
        .map(|_| {
            Some(MapView {
                channels: 64,
                height: 112,
                width: 200,
                data: &feats,
            })
        })
        .collect();
    g.bench_function("apply_maps_6x64x112x200_to_64x25x50", |b| {
        b.iter(|| feat_lut.apply_maps(black_box(&maps)).map(|m| m.data.len()))
    });
    g.finish();
}

criterion_group!(benches, ipm);
criterion_main!(benches);
