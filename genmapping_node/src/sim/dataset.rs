//! The versioned dataset on disk (format in `FORMAT.md`): writer with whole-frame atomicity,
//! and a reader for training and evaluation.

use std::fs;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use image::ImageEncoder;
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::world::MapElement;
use super::{CameraImage, GpsFix, Pose2, SimError, SimFrame};
use crate::geometry::Rig;
use crate::grid::BevGrid;

/// Version of the on-disk format written by this code.
pub const FORMAT_VERSION: u32 = 1;
/// The `format` field of every manifest.
pub const FORMAT_NAME: &str = "genmapping-sim";
/// File name of the calibration (the rig YAML as rendered).
pub const CALIBRATION_FILE: &str = "calibration.yaml";
/// File name of the OSM extract.
pub const OSM_FILE: &str = "osm.osm";

/// The grid as stored in the manifest.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridSpec {
    /// Smallest x, metres.
    pub x_min: f64,
    /// Smallest y, metres.
    pub y_min: f64,
    /// Cell size, metres.
    pub resolution: f64,
    /// Columns (x).
    pub cols: usize,
    /// Rows (y).
    pub rows: usize,
}

impl From<BevGrid> for GridSpec {
    fn from(g: BevGrid) -> Self {
        Self {
            x_min: g.x_min,
            y_min: g.y_min,
            resolution: g.resolution,
            cols: g.cols,
            rows: g.rows,
        }
    }
}

/// One camera in the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraEntry {
    /// Name (file stem of its images).
    pub name: String,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
}

/// One complete frame in the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameEntry {
    /// Frame index.
    pub index: usize,
    /// Folder relative to the dataset root.
    pub dir: String,
    /// Time since the first frame, seconds.
    pub stamp_s: f64,
}

/// `manifest.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Always [`FORMAT_NAME`].
    pub format: String,
    /// [`FORMAT_VERSION`] at writing.
    pub version: u32,
    /// Rig name.
    pub rig: String,
    /// `procedural` or `lanelet2`.
    pub world: String,
    /// Map file the world came from, if any.
    pub map: Option<String>,
    /// World and noise seed.
    pub seed: u64,
    /// Frame period, seconds.
    pub frame_period_s: f64,
    /// BEV grid of the ground truth.
    pub grid: GridSpec,
    /// Cameras in rig order.
    pub cameras: Vec<CameraEntry>,
    /// WGS84 origin of the world's ENU frame: [lat, lon] degrees.
    pub geo_origin: [f64; 2],
    /// Corruption applied to the images (`NAME:LEVEL`), if any.
    pub corruption: Option<String>,
    /// Ground truth line thickness, cells.
    pub gt_thickness_cells: f32,
    /// Complete frames, in order.
    pub frames: Vec<FrameEntry>,
}

/// `frames/NNNNNN/frame.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameMeta {
    /// Frame index.
    pub index: usize,
    /// Time since the first frame, seconds.
    pub stamp_s: f64,
    /// Exact ego pose in `map`.
    pub pose: Pose2,
    /// Noisy GPS fix.
    pub gps: GpsFix,
    /// Per camera (rig order): whether a corruption blacked it out.
    pub dropped: Vec<bool>,
}

/// `frames/NNNNNN/gt.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GtPolylines {
    /// Coordinate frame of the points (`base_link`).
    pub frame_id: String,
    /// Elements clipped to the grid.
    pub elements: Vec<MapElement>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SimError + '_ {
    move |source| SimError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `bytes` to `path` by way of a temporary file in the same folder and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SimError> {
    crate::atomic::write_atomic(path, bytes).map_err(io(path))
}

/// Encodes an 8-bit PNG (fast compression: datasets are large and written often).
pub fn write_png(
    path: &Path,
    width: usize,
    height: usize,
    color: image::ExtendedColorType,
    data: &[u8],
) -> Result<(), SimError> {
    let channels = match color {
        image::ExtendedColorType::Rgb8 => 3,
        image::ExtendedColorType::L8 => 1,
        other => {
            return Err(SimError::Image {
                path: path.to_path_buf(),
                reason: format!("unsupported colour type {other:?}"),
            });
        }
    };
    // The encoder panics on a buffer of the wrong length; say so as an error instead.
    if data.len() != width * height * channels {
        return Err(SimError::Image {
            path: path.to_path_buf(),
            reason: format!(
                "{} bytes for a {width}×{height}×{channels} image",
                data.len()
            ),
        });
    }
    let file = fs::File::create(path).map_err(io(path))?;
    let enc = PngEncoder::new_with_quality(
        BufWriter::new(file),
        CompressionType::Fast,
        FilterType::Adaptive,
    );
    enc.write_image(data, width as u32, height as u32, color)
        .map_err(|e| SimError::Image {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })
}

fn read_png(path: &Path) -> Result<image::DynamicImage, SimError> {
    image::open(path).map_err(|e| SimError::Image {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })
}

/// Writes a dataset frame by frame; an interrupted run leaves only complete frames.
#[derive(Debug)]
pub struct DatasetWriter {
    dir: PathBuf,
    manifest: Manifest,
}

impl DatasetWriter {
    /// Starts a dataset in `dir` (created; must be empty or absent) with its calibration and
    /// OSM extract; `manifest.frames` is ignored.
    pub fn create(
        dir: &Path,
        mut manifest: Manifest,
        rig: &Rig,
        osm_xml: &str,
    ) -> Result<Self, SimError> {
        if dir.exists() {
            let mut entries = fs::read_dir(dir).map_err(io(dir))?;
            if entries.next().is_some() {
                return Err(SimError::BadArgument(format!(
                    "output folder {} is not empty",
                    dir.display()
                )));
            }
        }
        fs::create_dir_all(dir.join("frames")).map_err(io(dir))?;
        write_atomic(&dir.join(CALIBRATION_FILE), rig.to_yaml().as_bytes())?;
        write_atomic(&dir.join(OSM_FILE), osm_xml.as_bytes())?;
        manifest.frames.clear();
        let w = Self {
            dir: dir.to_path_buf(),
            manifest,
        };
        w.write_manifest()?;
        Ok(w)
    }

    fn write_manifest(&self) -> Result<(), SimError> {
        let path = self.dir.join("manifest.json");
        let text = serde_json::to_string_pretty(&self.manifest).map_err(|e| SimError::Format {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        write_atomic(&path, text.as_bytes())
    }

    /// The manifest as written so far.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// Writes one frame into a temporary folder, renames it into place, then rewrites the
    /// manifest (atomically) to list it.
    pub fn write_frame(&mut self, frame: &SimFrame) -> Result<(), SimError> {
        let frames = self.dir.join("frames");
        let name = format!("{:06}", frame.index);
        let tmp = tempfile::Builder::new()
            .prefix(&format!(".tmp-{name}-"))
            .tempdir_in(&frames)
            .map_err(io(&frames))?;
        let t = tmp.path();
        fs::create_dir(t.join("images")).map_err(io(t))?;
        fs::create_dir(t.join("pv_gt")).map_err(io(t))?;
        let jobs: Vec<(PathBuf, usize, usize, image::ExtendedColorType, &[u8])> = frame
            .images
            .iter()
            .zip(&frame.perspective_gt)
            .flat_map(|(im, pv)| {
                [
                    (
                        t.join("images").join(format!("{}.png", im.name)),
                        im.width,
                        im.height,
                        image::ExtendedColorType::Rgb8,
                        im.rgb.as_slice(),
                    ),
                    (
                        t.join("pv_gt").join(format!("{}.png", im.name)),
                        im.width,
                        im.height,
                        image::ExtendedColorType::L8,
                        pv.as_slice(),
                    ),
                ]
            })
            .chain([(
                t.join("gt.png"),
                frame.grid.cols,
                frame.grid.rows,
                image::ExtendedColorType::L8,
                frame.gt.as_slice(),
            )])
            .collect();
        jobs.par_iter()
            .map(|(p, w, h, c, d)| write_png(p, *w, *h, *c, d))
            .collect::<Result<Vec<()>, SimError>>()?;
        let meta = FrameMeta {
            index: frame.index,
            stamp_s: frame.stamp_s,
            pose: frame.pose,
            gps: frame.gps,
            dropped: frame.images.iter().map(|i| i.dropped).collect(),
        };
        let polylines = GtPolylines {
            frame_id: "base_link".into(),
            elements: frame.elements.clone(),
        };
        let json = |p: &Path, v: &dyn erased::Json| -> Result<(), SimError> {
            fs::write(p, v.to_json()).map_err(io(p))
        };
        json(&t.join("frame.json"), &meta)?;
        json(&t.join("gt.json"), &polylines)?;
        let dest = frames.join(&name);
        let kept = tmp.keep();
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            fs::set_permissions(&kept, fs::Permissions::from_mode(0o755)).map_err(io(&kept))?;
        }
        if let Err(source) = fs::rename(&kept, &dest) {
            let _ = fs::remove_dir_all(&kept);
            return Err(SimError::Io { path: dest, source });
        }
        self.manifest.frames.push(FrameEntry {
            index: frame.index,
            dir: format!("frames/{name}"),
            stamp_s: frame.stamp_s,
        });
        self.write_manifest()
    }
}

/// Serializing our own plain structs to JSON cannot fail; one helper for both kinds.
mod erased {
    /// A value that serializes to pretty JSON.
    pub trait Json {
        /// The JSON text.
        fn to_json(&self) -> String;
    }
    impl<T: serde::Serialize> Json for T {
        fn to_json(&self) -> String {
            serde_json::to_string_pretty(self).unwrap_or_default()
        }
    }
}

/// A dataset opened for reading.
#[derive(Debug, Clone)]
pub struct Dataset {
    dir: PathBuf,
    manifest: Manifest,
    rig: Rig,
}

impl Dataset {
    /// Opens the dataset in `dir`: reads and checks the manifest and calibration.
    pub fn open(dir: &Path) -> Result<Self, SimError> {
        let path = dir.join("manifest.json");
        let text = fs::read_to_string(&path).map_err(io(&path))?;
        let manifest: Manifest = serde_json::from_str(&text).map_err(|e| SimError::Format {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        if manifest.format != FORMAT_NAME || manifest.version > FORMAT_VERSION {
            return Err(SimError::Format {
                path,
                reason: format!(
                    "format {} version {} is not {FORMAT_NAME} ≤ {FORMAT_VERSION}",
                    manifest.format, manifest.version
                ),
            });
        }
        let rig = Rig::load(&dir.join(CALIBRATION_FILE))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            manifest,
            rig,
        })
    }

    /// The manifest.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// The rig at the stored image size.
    pub fn rig(&self) -> &Rig {
        &self.rig
    }

    /// The BEV grid of the ground truth.
    pub fn grid(&self) -> Result<BevGrid, SimError> {
        let g = self.manifest.grid;
        BevGrid::new(
            [g.x_min, g.x_min + g.cols as f64 * g.resolution],
            [g.y_min, g.y_min + g.rows as f64 * g.resolution],
            g.resolution,
        )
        .map_err(|e| SimError::Format {
            path: self.dir.join("manifest.json"),
            reason: e.to_string(),
        })
    }

    /// The OSM extract of the world.
    pub fn osm_path(&self) -> PathBuf {
        self.dir.join(OSM_FILE)
    }

    /// Number of complete frames.
    pub fn len(&self) -> usize {
        self.manifest.frames.len()
    }

    /// Whether there are no frames.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Reads the `k`-th frame of the manifest (images, ground truth, pose, GPS).
    pub fn frame(&self, k: usize) -> Result<SimFrame, SimError> {
        let entry = self.manifest.frames.get(k).ok_or_else(|| {
            SimError::BadArgument(format!(
                "frame {k} not in {} ({} frames)",
                self.dir.display(),
                self.len()
            ))
        })?;
        let fdir = self.dir.join(&entry.dir);
        let read_json = |name: &str| -> Result<String, SimError> {
            let p = fdir.join(name);
            fs::read_to_string(&p).map_err(io(&p))
        };
        let fmt_err = |name: &str, e: serde_json::Error| SimError::Format {
            path: fdir.join(name),
            reason: e.to_string(),
        };
        let meta: FrameMeta = serde_json::from_str(&read_json("frame.json")?)
            .map_err(|e| fmt_err("frame.json", e))?;
        let polys: GtPolylines =
            serde_json::from_str(&read_json("gt.json")?).map_err(|e| fmt_err("gt.json", e))?;
        let grid = self.grid()?;
        let gt_path = fdir.join("gt.png");
        let gt = read_png(&gt_path)?.into_luma8();
        if (gt.width() as usize, gt.height() as usize) != (grid.cols, grid.rows) {
            return Err(SimError::Format {
                path: gt_path,
                reason: format!(
                    "{}×{} is not the grid's {}×{}",
                    gt.width(),
                    gt.height(),
                    grid.cols,
                    grid.rows
                ),
            });
        }
        let mut images = Vec::new();
        let mut pv = Vec::new();
        for (i, cam) in self.manifest.cameras.iter().enumerate() {
            let ip = fdir.join("images").join(format!("{}.png", cam.name));
            let im = read_png(&ip)?.into_rgb8();
            let pp = fdir.join("pv_gt").join(format!("{}.png", cam.name));
            let p = read_png(&pp)?.into_luma8();
            images.push(CameraImage {
                name: cam.name.clone(),
                width: im.width() as usize,
                height: im.height() as usize,
                rgb: im.into_raw(),
                dropped: meta.dropped.get(i).copied().unwrap_or(false),
            });
            pv.push(p.into_raw());
        }
        Ok(SimFrame {
            index: meta.index,
            stamp_s: meta.stamp_s,
            pose: meta.pose,
            gps: meta.gps,
            images,
            grid,
            gt: gt.into_raw(),
            elements: polys.elements,
            perspective_gt: pv,
        })
    }
}
