//! Renders a flat painted road through every camera of a rig, to try `genmapping ipm` on.
//!
//! `cargo run --release --example flat_road_images -- params/rigs/nuscenes.yaml OUT_DIR [SCALE]`
//! writes `OUT_DIR/<camera>.png`. The road is a flat plane (no curbs, no vehicles: the full
//! scene renderer is `genmapping sim`): asphalt, dashed white lane dividers 3.5 m apart, solid
//! edge lines, a zebra crossing 12 m ahead and grass beyond the road edges.

use std::path::PathBuf;

use anyhow::{Context, Result};
use genmapping::geometry::Rig;
use genmapping::ipm::render_plane;

/// Colour of the flat road scene at (x, y) metres in base_link.
fn road(x: f64, y: f64) -> [u8; 3] {
    let asphalt = [70, 72, 75];
    let paint = [235, 235, 225];
    let grass = [60, 120, 50];
    if y.abs() > 7.6 {
        return grass;
    }
    // Solid edge lines at |y| = 7.0 m, 0.15 m wide.
    if (y.abs() - 7.0).abs() < 0.075 {
        return paint;
    }
    // Zebra: 0.5 m stripes, 0.5 m gaps, 3 m deep, from x = 12 m.
    if (12.0..15.0).contains(&x) && (y * 2.0).floor() as i64 % 2 == 0 {
        return paint;
    }
    // Dashed dividers at y = ±1.75, ±5.25 (3 m dash, 6 m gap), solid centre line at y = 0.
    let dashed = [-5.25, -1.75, 1.75, 5.25]
        .iter()
        .any(|&c| (y - c).abs() < 0.06 && x.rem_euclid(9.0) < 3.0);
    if dashed || y.abs() < 0.06 {
        return paint;
    }
    asphalt
}

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let usage = "usage: flat_road_images RIG.yaml OUT_DIR [SCALE]";
    let rig_path = PathBuf::from(args.next().context(usage)?);
    let out = PathBuf::from(args.next().context(usage)?);
    let scale: f64 = args.next().map_or(Ok(0.5), |s| s.parse()).context(usage)?;
    let rig = Rig::load(&rig_path)?;
    let sizes: Vec<_> = rig
        .cameras
        .iter()
        .map(|c| {
            let w = (c.model.width as f64 * scale).round() as u32;
            let h = (c.model.height as f64 * scale).round() as u32;
            (w.max(1), h.max(1))
        })
        .collect();
    let rig = rig.resized(&sizes)?;
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    for cam in &rig.cameras {
        let pixels = render_plane(cam, 0.0, [150, 180, 220], road);
        let path = out.join(format!("{}.png", cam.model.name.to_lowercase()));
        image::save_buffer(
            &path,
            &pixels,
            cam.model.width,
            cam.model.height,
            image::ExtendedColorType::Rgb8,
        )
        .with_context(|| format!("writing {}", path.display()))?;
        println!("{}", path.display());
    }
    Ok(())
}
