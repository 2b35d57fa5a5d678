//! Inverse Perspective Mapping: look-up tables from a rig to the BEV plane, and their use on
//! camera images (image IPM), feature maps (feature IPM) and probability maps (map IPM).
//!
//! Every BEV cell centre at height `plane_height` in `base_link` is projected into every camera
//! (paper Eq. 1–4); where it lands on the image it is sampled bilinearly, and a cell seen by
//! several cameras takes their mean. Cells seen by none are 0 and flagged invalid. Points behind
//! a camera, beyond its lens model or outside its image are never sampled.

use nalgebra::Point3;
use rayon::prelude::*;
use thiserror::Error;

use crate::geometry::{CameraModel, Rig, RigCamera};
use crate::grid::BevGrid;

/// Input that does not fit the look-up table it is applied with.
#[derive(Debug, Error, PartialEq)]
pub enum IpmError {
    /// The number of images differs from the number of cameras of the table.
    #[error("expected {expected} camera inputs, got {got}")]
    CameraCount {
        /// Cameras in the table.
        expected: usize,
        /// Inputs given.
        got: usize,
    },
    /// An image or feature map has another size than the table was built for.
    #[error(
        "camera {camera}: input is {got_w}×{got_h}, the look-up table was built for {want_w}×{want_h}"
    )]
    Size {
        /// Camera name.
        camera: String,
        /// Input width.
        got_w: usize,
        /// Input height.
        got_h: usize,
        /// Table width.
        want_w: usize,
        /// Table height.
        want_h: usize,
    },
    /// A buffer's length does not match its stated shape.
    #[error("camera {camera}: buffer holds {got} values, its shape needs {want}")]
    Buffer {
        /// Camera name.
        camera: String,
        /// Values present.
        got: usize,
        /// Values needed.
        want: usize,
    },
    /// Feature maps of one call disagree in channel count.
    #[error("camera {camera}: {got} channels, the other cameras have {want}")]
    Channels {
        /// Camera name.
        camera: String,
        /// Channels of this map.
        got: usize,
        /// Channels of the first map.
        want: usize,
    },
}

/// A borrowed interleaved RGB8 image, row-major.
#[derive(Debug, Clone, Copy)]
pub struct RgbView<'a> {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `height · width · 3` bytes.
    pub data: &'a [u8],
}

/// A borrowed channel-major f32 map of one camera: features or class probabilities.
#[derive(Debug, Clone, Copy)]
pub struct MapView<'a> {
    /// Channels C.
    pub channels: usize,
    /// Height h.
    pub height: usize,
    /// Width w.
    pub width: usize,
    /// Tensor of shape [C, h, w], row-major.
    pub data: &'a [f32],
}

/// One bilinear sample of one camera for one cell.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Tap {
    /// Index of the cell in the grid (row-major).
    cell: u32,
    /// Index of the top-left pixel, `y0 · width + x0`.
    offset: u32,
    /// Step to the right neighbour (1, or 0 on the last column).
    dx: u32,
    /// Step to the lower neighbour (width, or 0 on the last row).
    dy: u32,
    /// Bilinear weight of the right neighbour.
    wx: f32,
    /// Bilinear weight of the lower neighbour.
    wy: f32,
}

/// The look-up table of one camera: which cells it sees, and where in its image.
#[derive(Debug, Clone)]
struct CameraLut {
    /// The camera it was built for (calibration, size and pose), to detect changes.
    camera: RigCamera,
    /// Samples in ascending cell order.
    taps: Vec<Tap>,
    /// The same samples split into [`BANDS`] bands of grid rows, each in ascending pixel
    /// order: image IPM reads megabytes of pixels into a small grid, so walking the image in
    /// order is what keeps it fast, and bands let threads own disjoint rows of the output.
    by_pixel: Vec<Vec<Tap>>,
}

impl CameraLut {
    fn build(camera: &RigCamera, grid: &BevGrid, plane_height: f64) -> Self {
        let model = &camera.model;
        let camera_from_base = camera.base_link_from_camera.inverse();
        let (w, h) = (model.width as usize, model.height as usize);
        let mut taps = Vec::new();
        for row in 0..grid.rows {
            for col in 0..grid.cols {
                let (x, y) = grid.cell_center(row, col);
                let p = camera_from_base * Point3::new(x, y, plane_height);
                let Some((u, v)) = model.project(&p.coords) else {
                    continue;
                };
                if !model.in_image(u, v) {
                    continue;
                }
                taps.push(bilinear_tap((row * grid.cols + col) as u32, u, v, w, h));
            }
        }
        let band_cells = band_rows(grid) * grid.cols;
        let mut by_pixel = vec![Vec::new(); BANDS];
        for t in &taps {
            by_pixel[t.cell as usize / band_cells].push(*t);
        }
        for band in &mut by_pixel {
            band.sort_unstable_by_key(|t| t.offset);
        }
        Self {
            camera: camera.clone(),
            taps,
            by_pixel,
        }
    }
}

/// Bands of grid rows that image IPM processes in parallel.
const BANDS: usize = 8;

/// Rows per band (the last band may be shorter).
fn band_rows(grid: &BevGrid) -> usize {
    grid.rows.div_ceil(BANDS).max(1)
}

/// The bilinear sample at (u, v), with the image border replicated for the outer half pixel.
fn bilinear_tap(cell: u32, u: f64, v: f64, w: usize, h: usize) -> Tap {
    let uc = u.clamp(0.0, (w - 1) as f64);
    let vc = v.clamp(0.0, (h - 1) as f64);
    let x0 = (uc.floor() as usize).min(w - 1);
    let y0 = (vc.floor() as usize).min(h - 1);
    Tap {
        cell,
        offset: (y0 * w + x0) as u32,
        dx: u32::from(x0 + 1 < w),
        dy: if y0 + 1 < h { w as u32 } else { 0 },
        wx: (uc - x0 as f64) as f32,
        wy: (vc - y0 as f64) as f32,
    }
}

/// The look-up tables of a whole rig onto one BEV grid at one plane height.
#[derive(Debug, Clone)]
pub struct IpmLut {
    grid: BevGrid,
    plane_height: f64,
    cameras: Vec<CameraLut>,
    /// Cell-major merge of all cameras: `cell_start[i]..cell_start[i + 1]` indexes `merged`.
    cell_start: Vec<u32>,
    /// (camera index, tap) in ascending cell order.
    merged: Vec<(u8, Tap)>,
}

/// The IPM image of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct IpmImage {
    /// The grid it covers.
    pub grid: BevGrid,
    /// Tensor of shape [rows, cols, 3], RGB8.
    pub rgb: Vec<u8>,
    /// Tensor of shape [rows, cols]: 255 where at least one camera sees the cell, else 0.
    pub mask: Vec<u8>,
    /// Tensor of shape [rows, cols]: how many cameras see each cell.
    pub count: Vec<u8>,
}

/// A feature or map IPM of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct MapIpm {
    /// The grid it covers.
    pub grid: BevGrid,
    /// Channels C.
    pub channels: usize,
    /// Tensor of shape [C, rows, cols].
    pub data: Vec<f32>,
    /// Tensor of shape [rows, cols]: how many cameras see each cell.
    pub count: Vec<u8>,
}

impl IpmLut {
    /// Builds the tables of every camera of `rig` (at its cameras' current image sizes).
    pub fn build(rig: &Rig, grid: &BevGrid, plane_height: f64) -> Self {
        let cameras = rig
            .cameras
            .par_iter()
            .map(|c| CameraLut::build(c, grid, plane_height))
            .collect();
        let mut lut = Self {
            grid: *grid,
            plane_height,
            cameras,
            cell_start: Vec::new(),
            merged: Vec::new(),
        };
        lut.merge();
        lut
    }

    /// Rebuilds only the cameras whose calibration, image size or pose differ from `rig`;
    /// returns how many were rebuilt. A different camera count rebuilds everything.
    pub fn update(&mut self, rig: &Rig) -> usize {
        if rig.cameras.len() != self.cameras.len() {
            *self = Self::build(rig, &self.grid, self.plane_height);
            return rig.cameras.len();
        }
        let (grid, h) = (self.grid, self.plane_height);
        let rebuilt: usize = self
            .cameras
            .par_iter_mut()
            .zip(&rig.cameras)
            .map(|(lut, cam)| {
                if lut.camera == *cam {
                    0
                } else {
                    *lut = CameraLut::build(cam, &grid, h);
                    1
                }
            })
            .sum();
        if rebuilt > 0 {
            self.merge();
        }
        rebuilt
    }

    fn merge(&mut self) {
        let n = self.grid.len();
        let mut counts = vec![0u32; n + 1];
        for lut in &self.cameras {
            for t in &lut.taps {
                counts[t.cell as usize + 1] += 1;
            }
        }
        for i in 0..n {
            counts[i + 1] += counts[i];
        }
        let mut next = counts.clone();
        let empty = Tap {
            cell: 0,
            offset: 0,
            dx: 0,
            dy: 0,
            wx: 0.0,
            wy: 0.0,
        };
        let mut merged = vec![(0u8, empty); counts[n] as usize];
        for (ci, lut) in self.cameras.iter().enumerate() {
            for t in &lut.taps {
                let slot = &mut next[t.cell as usize];
                merged[*slot as usize] = (ci as u8, *t);
                *slot += 1;
            }
        }
        self.cell_start = counts;
        self.merged = merged;
    }

    /// The grid the tables map onto.
    pub fn grid(&self) -> &BevGrid {
        &self.grid
    }

    /// The ground plane height in `base_link` (metres).
    pub fn plane_height(&self) -> f64 {
        self.plane_height
    }

    /// The camera models the tables were built for, in rig order.
    pub fn cameras(&self) -> impl Iterator<Item = &CameraModel> {
        self.cameras.iter().map(|c| &c.camera.model)
    }

    /// How many cameras see each cell when all of them deliver.
    pub fn coverage_count(&self) -> Vec<u8> {
        self.cell_start
            .windows(2)
            .map(|w| (w[1] - w[0]).min(255) as u8)
            .collect()
    }

    /// Fraction of the grid's cells that at least one camera sees.
    pub fn coverage(&self) -> f64 {
        let seen = self.cell_start.windows(2).filter(|w| w[1] > w[0]).count();
        seen as f64 / self.grid.len() as f64
    }

    /// Number of cells camera `index` sees.
    pub fn camera_cells(&self, index: usize) -> usize {
        self.cameras.get(index).map_or(0, |c| c.taps.len())
    }

    fn check_sizes(&self, sizes: &[Option<(usize, usize)>]) -> Result<(), IpmError> {
        if sizes.len() != self.cameras.len() {
            return Err(IpmError::CameraCount {
                expected: self.cameras.len(),
                got: sizes.len(),
            });
        }
        for (lut, size) in self.cameras.iter().zip(sizes) {
            let m = &lut.camera.model;
            let want = (m.width as usize, m.height as usize);
            if let Some(got) = *size
                && got != want
            {
                return Err(IpmError::Size {
                    camera: m.name.clone(),
                    got_w: got.0,
                    got_h: got.1,
                    want_w: want.0,
                    want_h: want.1,
                });
            }
        }
        Ok(())
    }

    /// IPM of RGB images, one per camera in rig order; `None` marks a camera with no image
    /// this frame (its cells fall back to the other cameras or become invalid).
    pub fn apply_rgb(&self, images: &[Option<RgbView<'_>>]) -> Result<IpmImage, IpmError> {
        let sizes: Vec<_> = images
            .iter()
            .map(|i| i.map(|i| (i.width, i.height)))
            .collect();
        self.check_sizes(&sizes)?;
        for (img, lut) in images.iter().zip(&self.cameras) {
            if let Some(img) = img {
                let want = img.width * img.height * 3;
                if img.data.len() != want {
                    return Err(IpmError::Buffer {
                        camera: lut.camera.model.name.clone(),
                        got: img.data.len(),
                        want,
                    });
                }
            }
        }
        let n = self.grid.len();
        let band_cells = band_rows(&self.grid) * self.grid.cols;
        let mut rgb = vec![0u8; n * 3];
        let mut mask = vec![0u8; n];
        let mut count = vec![0u8; n];
        rgb.par_chunks_mut(band_cells * 3)
            .zip(mask.par_chunks_mut(band_cells))
            .zip(count.par_chunks_mut(band_cells))
            .enumerate()
            .for_each(|(band, ((rgb, mask), hits))| {
                let first = band * band_cells;
                let mut acc = vec![0.0f32; hits.len() * 3];
                for (lut, img) in self.cameras.iter().zip(images) {
                    let Some(img) = img else { continue };
                    let d = img.data;
                    for t in &lut.by_pixel[band] {
                        let o = t.offset as usize * 3;
                        let (dx, dy) = (t.dx as usize * 3, t.dy as usize * 3);
                        let (w00, w10) = ((1.0 - t.wx) * (1.0 - t.wy), t.wx * (1.0 - t.wy));
                        let (w01, w11) = ((1.0 - t.wx) * t.wy, t.wx * t.wy);
                        let cell = t.cell as usize - first;
                        let a = &mut acc[cell * 3..cell * 3 + 3];
                        for (c, a) in a.iter_mut().enumerate() {
                            *a += w00 * f32::from(d[o + c])
                                + w10 * f32::from(d[o + dx + c])
                                + w01 * f32::from(d[o + dy + c])
                                + w11 * f32::from(d[o + dx + dy + c]);
                        }
                        hits[cell] = hits[cell].saturating_add(1);
                    }
                }
                for (cell, &k) in hits.iter().enumerate() {
                    if k > 0 {
                        let inv = 1.0 / f32::from(k);
                        for c in 0..3 {
                            rgb[cell * 3 + c] =
                                (acc[cell * 3 + c] * inv).round().clamp(0.0, 255.0) as u8;
                        }
                        mask[cell] = 255;
                    }
                }
            });
        Ok(IpmImage {
            grid: self.grid,
            rgb,
            mask,
            count,
        })
    }

    /// Feature IPM: per-camera feature maps [C, h, w] (all with the same C, each at the size
    /// this table was built for) → [C, rows, cols], the mean over the cameras that see a cell.
    pub fn apply_maps(&self, maps: &[Option<MapView<'_>>]) -> Result<MapIpm, IpmError> {
        let sizes: Vec<_> = maps
            .iter()
            .map(|m| m.map(|m| (m.width, m.height)))
            .collect();
        self.check_sizes(&sizes)?;
        let mut channels = None;
        for (m, lut) in maps.iter().zip(&self.cameras) {
            if let Some(m) = m {
                let name = || lut.camera.model.name.clone();
                let want = m.channels * m.width * m.height;
                if m.data.len() != want {
                    return Err(IpmError::Buffer {
                        camera: name(),
                        got: m.data.len(),
                        want,
                    });
                }
                match channels {
                    None => channels = Some(m.channels),
                    Some(c) if c != m.channels => {
                        return Err(IpmError::Channels {
                            camera: name(),
                            got: m.channels,
                            want: c,
                        });
                    }
                    _ => {}
                }
            }
        }
        let channels = channels.unwrap_or(0);
        let n = self.grid.len();
        let mut data = vec![0.0f32; channels * n];
        let mut count = vec![0u8; n];
        // Cell-major accumulation into a [rows, cols, C] scratch keeps each cell's channels
        // together while threads split the rows; transposed to [C, rows, cols] at the end.
        let cols = self.grid.cols;
        let mut scratch = vec![0.0f32; n * channels.max(1)];
        scratch
            .par_chunks_mut(cols * channels.max(1))
            .zip(count.par_chunks_mut(cols))
            .enumerate()
            .for_each(|(row, (acc_row, count_row))| {
                for col in 0..cols {
                    let cell = row * cols + col;
                    let taps = &self.merged
                        [self.cell_start[cell] as usize..self.cell_start[cell + 1] as usize];
                    let acc = &mut acc_row[col * channels..(col + 1) * channels];
                    let mut k = 0u32;
                    for &(ci, t) in taps {
                        let Some(m) = maps[ci as usize] else {
                            continue;
                        };
                        let plane = m.width * m.height;
                        let o = t.offset as usize;
                        let (dx, dy) = (t.dx as usize, t.dy as usize);
                        let (w00, w10) = ((1.0 - t.wx) * (1.0 - t.wy), t.wx * (1.0 - t.wy));
                        let (w01, w11) = ((1.0 - t.wx) * t.wy, t.wx * t.wy);
                        for (c, a) in acc.iter_mut().enumerate() {
                            let d = &m.data[c * plane..];
                            *a += w00 * d[o]
                                + w10 * d[o + dx]
                                + w01 * d[o + dy]
                                + w11 * d[o + dx + dy];
                        }
                        k += 1;
                    }
                    if k > 0 {
                        let inv = 1.0 / k as f32;
                        acc.iter_mut().for_each(|a| *a *= inv);
                        count_row[col] = k.min(255) as u8;
                    }
                }
            });
        for cell in 0..n {
            for c in 0..channels {
                data[c * n + cell] = scratch[cell * channels + c];
            }
        }
        Ok(MapIpm {
            grid: self.grid,
            channels,
            data,
            count,
        })
    }
}

/// IPM as a gather table: every output cell is a weighted sum of at most `taps` source values,
/// so a tensor library can run (and differentiate) it as one gather and one sum.
///
/// The source is the cameras' maps concatenated in rig order, each [h, w] row-major (one
/// channel; every channel uses the same table). Weights already include the bilinear factors
/// and the 1/n mean over the cameras that see the cell; unused slots have weight 0.
#[derive(Debug, Clone, PartialEq)]
pub struct SparseIpm {
    /// Output cells (grid rows · cols).
    pub cells: usize,
    /// Slots per cell K.
    pub taps: usize,
    /// Length of the concatenated source (Σ h·w over cameras).
    pub source_len: usize,
    /// Tensor of shape [K, cells]: index into the source.
    pub index: Vec<u32>,
    /// Tensor of shape [K, cells]: weight of that source value.
    pub weight: Vec<f32>,
    /// Tensor of shape [cells]: how many of the present cameras see each cell.
    pub count: Vec<u8>,
}

impl SparseIpm {
    /// The same table with the grid mirrored top to bottom (y → −y on a grid symmetric about
    /// y = 0): output row r takes what row `rows − 1 − r` took.
    pub fn flip_rows(&self, rows: usize) -> Self {
        let cols = self.cells / rows.max(1);
        let mut out = self.clone();
        for k in 0..self.taps {
            for r in 0..rows {
                let src = k * self.cells + (rows - 1 - r) * cols;
                let dst = k * self.cells + r * cols;
                out.index[dst..dst + cols].copy_from_slice(&self.index[src..src + cols]);
                out.weight[dst..dst + cols].copy_from_slice(&self.weight[src..src + cols]);
            }
        }
        for r in 0..rows {
            let (src, dst) = ((rows - 1 - r) * cols, r * cols);
            out.count[dst..dst + cols].copy_from_slice(&self.count[src..src + cols]);
        }
        out
    }

    /// Applies the table to a one-channel source in plain Rust (the reference for the tensor
    /// form, and what tests compare against).
    pub fn apply(&self, source: &[f32]) -> Vec<f32> {
        let mut out = vec![0.0f32; self.cells];
        for k in 0..self.taps {
            let idx = &self.index[k * self.cells..(k + 1) * self.cells];
            let w = &self.weight[k * self.cells..(k + 1) * self.cells];
            for (o, (&i, &w)) in out.iter_mut().zip(idx.iter().zip(w)) {
                if w != 0.0 {
                    *o += w * source[i as usize];
                }
            }
        }
        out
    }
}

impl IpmLut {
    /// The table as a [`SparseIpm`] over the cameras marked present (rig order); a cell seen
    /// only by absent cameras gets no taps, as in [`IpmLut::apply_maps`].
    pub fn sparse(&self, present: &[bool]) -> SparseIpm {
        let is_present = |ci: usize| present.get(ci).copied().unwrap_or(false);
        let mut offsets = Vec::with_capacity(self.cameras.len());
        let mut source_len = 0usize;
        for lut in &self.cameras {
            offsets.push(source_len);
            source_len += lut.camera.model.width as usize * lut.camera.model.height as usize;
        }
        let n = self.grid.len();
        let mut count = vec![0u8; n];
        let mut max_cams = 0usize;
        for (cell, c) in count.iter_mut().enumerate() {
            let taps =
                &self.merged[self.cell_start[cell] as usize..self.cell_start[cell + 1] as usize];
            let k = taps
                .iter()
                .filter(|(ci, _)| is_present(*ci as usize))
                .count();
            *c = k.min(255) as u8;
            max_cams = max_cams.max(k);
        }
        let taps = 4 * max_cams.max(1);
        let mut index = vec![0u32; taps * n];
        let mut weight = vec![0.0f32; taps * n];
        for cell in 0..n {
            let k = count[cell] as usize;
            if k == 0 {
                continue;
            }
            let inv = 1.0 / k as f32;
            let cell_taps =
                &self.merged[self.cell_start[cell] as usize..self.cell_start[cell + 1] as usize];
            let mut slot = 0;
            for &(ci, t) in cell_taps {
                if !is_present(ci as usize) {
                    continue;
                }
                let base = (offsets[ci as usize] + t.offset as usize) as u32;
                let corners = [
                    (base, (1.0 - t.wx) * (1.0 - t.wy)),
                    (base + t.dx, t.wx * (1.0 - t.wy)),
                    (base + t.dy, (1.0 - t.wx) * t.wy),
                    (base + t.dx + t.dy, t.wx * t.wy),
                ];
                for (i, w) in corners {
                    index[slot * n + cell] = i;
                    weight[slot * n + cell] = w * inv;
                    slot += 1;
                }
            }
        }
        SparseIpm {
            cells: n,
            taps,
            source_len,
            index,
            weight,
            count,
        }
    }
}

/// Keeps an [`IpmLut`] per grid and rebuilds only the cameras whose calibration or pose change.
#[derive(Debug, Default)]
pub struct IpmCache {
    lut: Option<IpmLut>,
    rebuilds: usize,
}

impl IpmCache {
    /// An empty cache.
    pub fn new() -> Self {
        Self::default()
    }

    /// The table for `rig` on `grid` at `plane_height`, built or updated as needed.
    pub fn get(&mut self, rig: &Rig, grid: &BevGrid, plane_height: f64) -> &IpmLut {
        if self
            .lut
            .as_ref()
            .is_some_and(|l| l.grid != *grid || l.plane_height != plane_height)
        {
            self.lut = None;
        }
        let mut built = false;
        let lut = self.lut.get_or_insert_with(|| {
            built = true;
            IpmLut::build(rig, grid, plane_height)
        });
        self.rebuilds += if built {
            rig.cameras.len()
        } else {
            lut.update(rig)
        };
        lut
    }

    /// How many camera tables have been (re)built since the cache was made.
    pub fn rebuilds(&self) -> usize {
        self.rebuilds
    }
}

/// Renders a flat textured ground plane at `plane_height` through one camera: the exact inverse
/// of IPM, for checking it and for example images. Pixels whose ray misses the plane get `sky`.
///
/// `texture(x, y)` gives the colour at (x, y) metres in `base_link`. The full scene renderer
/// (curbs, vehicles, lighting) lives in `sim`.
pub fn render_plane(
    camera: &RigCamera,
    plane_height: f64,
    sky: [u8; 3],
    texture: impl Fn(f64, f64) -> [u8; 3] + Sync,
) -> Vec<u8> {
    let m = &camera.model;
    let (w, h) = (m.width as usize, m.height as usize);
    let origin = camera.base_link_from_camera.translation.vector;
    let rot = camera.base_link_from_camera.rotation;
    let mut out = vec![0u8; w * h * 3];
    out.par_chunks_mut(w * 3).enumerate().for_each(|(v, row)| {
        for u in 0..w {
            let px = &mut row[u * 3..u * 3 + 3];
            let color = m.unproject(u as f64, v as f64).and_then(|ray| {
                let dir = rot * ray;
                // Ray origin + t·dir hits z = plane_height for t > 0 only when looking down at it.
                let t = (plane_height - origin.z) / dir.z;
                (dir.z.abs() > 1e-9 && t > 0.0).then(|| {
                    let hit = origin + dir * t;
                    texture(hit.x, hit.y)
                })
            });
            px.copy_from_slice(&color.unwrap_or(sky));
        }
    });
    out
}

#[cfg(test)]
mod tests;
