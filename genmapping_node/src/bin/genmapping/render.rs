//! Bird's-eye pictures shared by the tools: grid-layout buffers turned so the ego's forward
//! direction is up and its left is left, class colours, polylines.

use genmapping::classes::class_color;
use genmapping::grid::BevGrid;
use genmapping::pipeline::MapOutput;
use genmapping::vectorize::VectorElement;
use image::{Rgb, RgbImage, imageops};

/// Gap between panels of a mosaic, pixels.
const GAP: u32 = 10;

/// Picture position of a base_link point (metres) in a panel drawn at `scale`.
fn to_px(grid: &BevGrid, scale: u32, p: [f64; 2]) -> (f64, f64) {
    // Image column: y_max on the left; image row: x_max at the top.
    let s = f64::from(scale);
    (
        (grid.y_max() - p[1]) / grid.resolution * s,
        (grid.x_max() - p[0]) / grid.resolution * s,
    )
}

/// A grid-layout buffer (`px(row, col)`) turned forward-up, left-left, scaled by `scale`.
pub fn bev_panel(grid: &BevGrid, scale: u32, px: impl Fn(usize, usize) -> [u8; 3]) -> RgbImage {
    let (w, h) = (grid.rows as u32, grid.cols as u32);
    let img = RgbImage::from_fn(w, h, |x, y| {
        let row = grid.rows - 1 - x as usize;
        let col = grid.cols - 1 - y as usize;
        Rgb(px(row, col))
    });
    let mut img = imageops::resize(&img, w * scale, h * scale, imageops::FilterType::Nearest);
    // Ego origin (x = 0, y = 0) as a small red cross.
    let (cx, cy) = to_px(grid, scale, [0.0, 0.0]);
    let (cx, cy) = (cx as i64, cy as i64);
    for d in -6i64..=6 {
        for (x, y) in [(cx + d, cy), (cx, cy + d)] {
            put(&mut img, x, y, [255, 0, 0]);
        }
    }
    img
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, Rgb(c));
    }
}

/// Draws `elements` (base_link metres) onto a panel made by [`bev_panel`] at `scale`, two
/// pixels wide, in `color`, or each in its class colour when `color` is `None`.
pub fn draw_elements(
    img: &mut RgbImage,
    grid: &BevGrid,
    scale: u32,
    elements: &[VectorElement],
    color: Option<[u8; 3]>,
) {
    for e in elements {
        let color = color.unwrap_or(class_color(e.class.id()));
        let mut pts: Vec<[f64; 2]> = e.points.clone();
        if e.closed
            && let Some(&first) = pts.first()
        {
            pts.push(first);
        }
        for w in pts.windows(2) {
            let (a, b) = (to_px(grid, scale, w[0]), to_px(grid, scale, w[1]));
            let steps = (a.0 - b.0).abs().max((a.1 - b.1).abs()).ceil().max(1.0) as usize;
            for k in 0..=steps {
                let t = k as f64 / steps as f64;
                let (x, y) = (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    put(img, x as i64 + dx, y as i64 + dy, color);
                }
            }
        }
    }
}

/// Panels side by side with a dark gap.
pub fn row(panels: &[RgbImage]) -> RgbImage {
    let w = panels
        .iter()
        .map(|p| p.width() + GAP)
        .sum::<u32>()
        .saturating_sub(GAP);
    let h = panels.iter().map(RgbImage::height).max().unwrap_or(0);
    let mut canvas = RgbImage::from_pixel(w.max(1), h.max(1), Rgb([30, 30, 30]));
    let mut x = 0i64;
    for p in panels {
        imageops::overlay(&mut canvas, p, x, 0);
        x += i64::from(p.width() + GAP);
    }
    canvas
}

/// One mapped frame: IPM image, OSM prior, prediction, ground truth (when given), and the
/// predicted polylines over the IPM image (with the true ones, thin and grey, under them).
pub fn map_mosaic(
    out: &MapOutput,
    gt: Option<&[u8]>,
    gt_elements: Option<&[VectorElement]>,
) -> RgbImage {
    let grid = &out.grid;
    let scale = 2;
    let cols = grid.cols;
    let ipm = |r: usize, c: usize| {
        let i = (r * cols + c) * 3;
        match out.ipm.rgb.get(i..i + 3) {
            Some(p) => [p[0], p[1], p[2]],
            None => [0, 0, 0],
        }
    };
    // Classes over the darkened IPM image, so prediction and truth can be told from the road
    // they were made of; unlabelled truth cells grey.
    let class_px = |cells: &[u8], r: usize, c: usize| {
        let v = cells.get(r * cols + c).copied().unwrap_or(0);
        if v == 0 {
            ipm(r, c).map(|x| x / 2)
        } else {
            class_color(v)
        }
    };
    let mut panels = vec![bev_panel(grid, scale, ipm)];
    if let Some(osm) = &out.prior_raster {
        panels.push(bev_panel(grid, scale, |r, c| {
            let v = osm.get(r * cols + c).copied().unwrap_or(0);
            [v / 2, v, v / 2]
        }));
    }
    panels.push(bev_panel(grid, scale, |r, c| class_px(&out.classes, r, c)));
    if let Some(gt) = gt {
        panels.push(bev_panel(grid, scale, |r, c| class_px(gt, r, c)));
    }
    let mut lines = bev_panel(grid, scale, |r, c| ipm(r, c).map(|v| v / 2));
    if let Some(truth) = gt_elements {
        // Ground truth under the prediction, in grey.
        draw_elements(&mut lines, grid, scale, truth, Some([150, 150, 150]));
    }
    draw_elements(&mut lines, grid, scale, &out.elements, None);
    panels.push(lines);
    row(&panels)
}
