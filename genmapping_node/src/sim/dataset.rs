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
use super::{CameraImage, DRIVABLE_UNKNOWN, GpsFix, Pose2, SimError, SimFrame};
use crate::classes::ElementClass;
use crate::geometry::Rig;
use crate::grid::BevGrid;

/// Version of the on-disk format written by this code (readers take every version up to it).
pub const FORMAT_VERSION: u32 = 2;
/// Ground-truth cell value of a cell that is not labelled at all (version 2; never scored).
pub const GT_UNLABELLED: u8 = 255;
/// File name of a frame's own calibration (version 2, `per_frame_calibration`).
pub const FRAME_CALIBRATION_FILE: &str = "calibration.yaml";
/// A frame's drivable area (optional; the simulator writes it).
pub const DRIVABLE_FILE: &str = "drivable.png";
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
    /// Whether the renderer's look was randomised (`sim --randomize`); absent: plain.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub randomized: bool,
    /// Largest turn of the ego off its route's heading, degrees (`sim --yaw-jitter`); absent: 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub yaw_jitter_deg: f64,
    /// Whether the procedural world has raised islands (`sim --islands`); absent: none.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub islands: bool,
    /// Whether the world's road edges were varied (`sim --edges`); absent: plain.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub edges: bool,
    /// Whether the procedural world's side roads and bends are oblique (`sim --oblique`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub oblique: bool,
    /// Whether street furniture stands along the route (`sim --furniture`); absent: none.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub furniture: bool,
    /// Whether a city frontage walls the route (`sim --city`); absent: none.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub city: bool,
    /// Whether buses and trucks are among the vehicles (`sim --heavy`); absent: none.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub heavy: bool,
    /// Whether the procedural world has parking lots (`sim --lots`); absent: none.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub lots: bool,
    /// Whether the procedural main road has one to four lanes each way with the ego in any
    /// (`sim --wide`); absent: one or two, the ego in the outer lane or either of two.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub wide: bool,
    /// Ground truth line thickness, cells.
    pub gt_thickness_cells: f32,
    /// Complete frames, in order.
    pub frames: Vec<FrameEntry>,
    /// Classes the ground truth labels (version 2; absent: all three). A class left out is
    /// never scored nor trained on: its cells may hold anything.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub labelled_classes: Option<Vec<ElementClass>>,
    /// The OSM extract of the dataset, relative to its folder (version 2; absent in version 1,
    /// which always has [`OSM_FILE`]; `null`: no extract, the prior stays empty).
    #[serde(default = "default_osm_file")]
    pub osm_file: Option<String>,
    /// How camera images are stored: `png` (RGB8, version 1) or `jpeg` (the source's own bytes).
    #[serde(default)]
    pub image_format: ImageFileFormat,
    /// Whether `pv_gt/` is stored; without it, readers leave [`SimFrame::perspective_gt`]
    /// empty and training projects the BEV ground truth into the cameras itself.
    #[serde(default = "yes")]
    pub pv_gt: bool,
    /// Whether each frame carries its own `calibration.yaml` (cameras captured at different
    /// instants while the car moves, or a rig re-calibrated between logs).
    #[serde(default)]
    pub per_frame_calibration: bool,
    /// Where the data comes from and under which licence (version 2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<Provenance>,
}

impl Manifest {
    /// The manifest of a dataset of `rig`'s cameras (at their image sizes) on `grid`, in the
    /// ENU frame at `geo_origin` ([lat, lon]): a synthetic drive's defaults everywhere else
    /// (PNG images, `pv_gt/`, the OSM extract, one calibration, every class labelled).
    pub fn new(rig: &Rig, grid: BevGrid, geo_origin: [f64; 2]) -> Self {
        Self {
            format: FORMAT_NAME.into(),
            version: FORMAT_VERSION,
            rig: rig.name.clone(),
            world: String::new(),
            map: None,
            seed: 0,
            frame_period_s: super::DEFAULT_FRAME_PERIOD_S,
            grid: GridSpec::from(grid),
            cameras: rig
                .cameras
                .iter()
                .map(|c| CameraEntry {
                    name: c.model.name.clone(),
                    width: c.model.width,
                    height: c.model.height,
                })
                .collect(),
            geo_origin,
            corruption: None,
            randomized: false,
            yaw_jitter_deg: 0.0,
            islands: false,
            edges: false,
            oblique: false,
            furniture: false,
            city: false,
            heavy: false,
            lots: false,
            wide: false,
            gt_thickness_cells: super::GT_THICKNESS_CELLS,
            frames: Vec::new(),
            labelled_classes: None,
            osm_file: default_osm_file(),
            image_format: ImageFileFormat::Png,
            pv_gt: true,
            per_frame_calibration: false,
            provenance: None,
        }
    }
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

fn default_osm_file() -> Option<String> {
    Some(OSM_FILE.to_string())
}

fn yes() -> bool {
    true
}

/// How a dataset stores its camera images.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImageFileFormat {
    /// `images/<CAM>.png`, RGB8.
    #[default]
    Png,
    /// `images/<CAM>.jpg`, the JPEG bytes as recorded (real data is never re-encoded).
    Jpeg,
}

impl ImageFileFormat {
    /// File extension of the images.
    pub fn extension(self) -> &'static str {
        match self {
            Self::Png => "png",
            Self::Jpeg => "jpg",
        }
    }
}

/// The origin of a dataset: what it was converted from, and its licence line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// Source dataset (`nuScenes v1.0-trainval`, `Argoverse 2 sensor`, …).
    pub dataset: String,
    /// Scene or log name within it.
    pub scene: String,
    /// Attribution and licence of the data.
    pub licence: String,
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
    /// Absolute stamp of the frame (the newest camera stamp), nanoseconds (version 2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stamp_ns: Option<i64>,
    /// Capture stamp of each camera (rig order), nanoseconds (version 2, real data).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_stamps_ns: Option<Vec<i64>>,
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
    read_image(path, image::ImageFormat::Png)
}

fn read_image(path: &Path, format: image::ImageFormat) -> Result<image::DynamicImage, SimError> {
    let bytes = fs::read(path).map_err(io(path))?;
    image::load_from_memory_with_format(&bytes, format).map_err(|e| SimError::Image {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })
}

/// One camera image of a frame to be written.
#[derive(Debug, Clone, Copy)]
pub enum ImageData<'a> {
    /// RGB8 pixels, stored as PNG.
    Rgb {
        /// Camera name (file stem).
        name: &'a str,
        /// Width, pixels.
        width: usize,
        /// Height, pixels.
        height: usize,
        /// Row-major RGB8.
        rgb: &'a [u8],
    },
    /// JPEG bytes, stored as they are.
    Jpeg {
        /// Camera name (file stem).
        name: &'a str,
        /// The JPEG file.
        bytes: &'a [u8],
    },
}

/// Everything a frame folder holds, borrowed from the caller.
#[derive(Debug, Clone)]
pub struct FrameFiles<'a> {
    /// `frame.json`.
    pub meta: FrameMeta,
    /// One image per camera, manifest order.
    pub images: Vec<ImageData<'a>>,
    /// Perspective ground truth per camera (image size), when the dataset stores it.
    pub perspective_gt: Option<&'a [Vec<u8>]>,
    /// Drivable area in the manifest grid (0, 1, [`DRIVABLE_UNKNOWN`]), when the frame has one.
    pub drivable: Option<&'a [u8]>,
    /// BEV ground truth in the manifest grid ([`GT_UNLABELLED`] where nothing is labelled).
    pub gt: &'a [u8],
    /// Ground-truth polylines in `base_link`.
    pub elements: &'a [MapElement],
    /// The frame's own calibration, when the dataset has one per frame.
    pub rig: Option<&'a Rig>,
}

/// Writes a dataset frame by frame; an interrupted run leaves only complete frames.
#[derive(Debug)]
pub struct DatasetWriter {
    dir: PathBuf,
    manifest: Manifest,
}

impl DatasetWriter {
    /// Starts a dataset in `dir` (created; must be empty or absent) with its calibration and,
    /// when `manifest.osm_file` names one, its OSM extract; `manifest.frames` is ignored.
    pub fn create(
        dir: &Path,
        mut manifest: Manifest,
        rig: &Rig,
        osm_xml: Option<&str>,
    ) -> Result<Self, SimError> {
        if dir.exists() && crate::files::dir_has_entries(dir).map_err(io(dir))? {
            return Err(SimError::BadArgument(format!(
                "output folder {} is not empty",
                dir.display()
            )));
        }
        match (&manifest.osm_file, osm_xml) {
            (Some(name), Some(_)) if name.contains(['/', '\\']) || name.starts_with('.') => {
                return Err(SimError::BadArgument(format!(
                    "OSM file name {name:?} must be a plain file name"
                )));
            }
            (Some(_), None) => manifest.osm_file = None,
            _ => {}
        }
        fs::create_dir_all(dir.join("frames")).map_err(io(dir))?;
        write_atomic(&dir.join(CALIBRATION_FILE), rig.to_yaml().as_bytes())?;
        if let (Some(name), Some(xml)) = (&manifest.osm_file, osm_xml) {
            write_atomic(&dir.join(name), xml.as_bytes())?;
        }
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

    /// The dataset folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Writes one simulated frame (PNG images, perspective ground truth).
    pub fn write_frame(&mut self, frame: &SimFrame) -> Result<(), SimError> {
        let meta = FrameMeta {
            index: frame.index,
            stamp_s: frame.stamp_s,
            pose: frame.pose,
            gps: frame.gps,
            dropped: frame.images.iter().map(|i| i.dropped).collect(),
            stamp_ns: None,
            camera_stamps_ns: None,
        };
        let files = FrameFiles {
            meta,
            images: frame
                .images
                .iter()
                .map(|im| ImageData::Rgb {
                    name: &im.name,
                    width: im.width,
                    height: im.height,
                    rgb: &im.rgb,
                })
                .collect(),
            perspective_gt: self
                .manifest
                .pv_gt
                .then_some(frame.perspective_gt.as_slice()),
            gt: &frame.gt,
            drivable: (!frame.drivable.is_empty()).then_some(frame.drivable.as_slice()),
            elements: &frame.elements,
            rig: None,
        };
        self.write_files(&files)
    }

    /// Writes one frame into a temporary folder, renames it into place, then rewrites the
    /// manifest (atomically) to list it.
    pub fn write_files(&mut self, frame: &FrameFiles<'_>) -> Result<(), SimError> {
        let index = frame.meta.index;
        self.check_frame(frame)?;
        let frames = self.dir.join("frames");
        let name = format!("{index:06}");
        let tmp = tempfile::Builder::new()
            .prefix(&format!(".tmp-{name}-"))
            .tempdir_in(&frames)
            .map_err(io(&frames))?;
        self.fill_frame_dir(frame, tmp.path())?;
        let entry = FrameEntry {
            index,
            dir: format!("frames/{name}"),
            stamp_s: frame.meta.stamp_s,
        };
        self.move_into_place(tmp, frames.join(&name), entry)
    }

    /// Refuses a frame that does not fit the dataset's cameras, grid or calibration.
    fn check_frame(&self, frame: &FrameFiles<'_>) -> Result<(), SimError> {
        let index = frame.meta.index;
        let cams = &self.manifest.cameras;
        if frame.images.len() != cams.len() {
            return Err(SimError::BadArgument(format!(
                "frame {index} has {} images for the dataset's {} cameras",
                frame.images.len(),
                cams.len()
            )));
        }
        let g = self.manifest.grid;
        let fits_grid = |what: &str, cells: usize| {
            if cells == g.cols * g.rows {
                Ok(())
            } else {
                Err(SimError::BadArgument(format!(
                    "frame {index}: {what} of {cells} cells for a {}×{} grid",
                    g.cols, g.rows
                )))
            }
        };
        fits_grid("ground truth", frame.gt.len())?;
        if let Some(d) = frame.drivable {
            fits_grid("drivable area", d.len())?;
        }
        if frame.rig.is_some() != self.manifest.per_frame_calibration {
            return Err(SimError::BadArgument(format!(
                "frame {index}: a frame calibration must be given exactly when the dataset \
                 has per-frame calibration"
            )));
        }
        Ok(())
    }

    /// Writes the frame's images, ground truth, calibration and metadata into folder `t`.
    fn fill_frame_dir(&self, frame: &FrameFiles<'_>, t: &Path) -> Result<(), SimError> {
        let g = self.manifest.grid;
        let mut pngs = self.camera_images(frame, t)?;
        if let Some(pv) = frame.perspective_gt {
            fs::create_dir(t.join("pv_gt")).map_err(io(t))?;
            for (im, p) in frame.images.iter().zip(pv) {
                if let ImageData::Rgb {
                    name,
                    width,
                    height,
                    ..
                } = *im
                {
                    pngs.push((
                        t.join("pv_gt").join(format!("{name}.png")),
                        width,
                        height,
                        image::ExtendedColorType::L8,
                        p.as_slice(),
                    ));
                }
            }
        }
        pngs.push((
            t.join("gt.png"),
            g.cols,
            g.rows,
            image::ExtendedColorType::L8,
            frame.gt,
        ));
        if let Some(d) = frame.drivable {
            pngs.push((
                t.join(DRIVABLE_FILE),
                g.cols,
                g.rows,
                image::ExtendedColorType::L8,
                d,
            ));
        }
        pngs.par_iter()
            .map(|(p, w, h, c, d)| write_png(p, *w, *h, *c, d))
            .collect::<Result<Vec<()>, SimError>>()?;
        if let Some(rig) = frame.rig {
            let p = t.join(FRAME_CALIBRATION_FILE);
            fs::write(&p, rig.to_yaml()).map_err(io(&p))?;
        }
        let polylines = GtPolylines {
            frame_id: "base_link".into(),
            elements: frame.elements.to_vec(),
        };
        let json = |p: &Path, v: &dyn erased::Json| -> Result<(), SimError> {
            fs::write(p, v.to_json()).map_err(io(p))
        };
        json(&t.join("frame.json"), &frame.meta)?;
        json(&t.join("gt.json"), &polylines)?;
        Ok(())
    }

    /// Writes the JPEG camera images into `t/images` and returns the PNG ones to encode.
    fn camera_images<'f>(
        &self,
        frame: &FrameFiles<'f>,
        t: &Path,
    ) -> Result<Vec<PngJob<'f>>, SimError> {
        let index = frame.meta.index;
        let cams = &self.manifest.cameras;
        fs::create_dir(t.join("images")).map_err(io(t))?;
        let mut pngs: Vec<PngJob<'f>> = Vec::new();
        for (im, cam) in frame.images.iter().zip(cams) {
            let ext = self.manifest.image_format.extension();
            let path = t.join("images").join(format!("{}.{ext}", cam.name));
            match (*im, self.manifest.image_format) {
                (
                    ImageData::Rgb {
                        width, height, rgb, ..
                    },
                    ImageFileFormat::Png,
                ) => {
                    pngs.push((path, width, height, image::ExtendedColorType::Rgb8, rgb));
                }
                (ImageData::Jpeg { bytes, .. }, ImageFileFormat::Jpeg) => {
                    fs::write(&path, bytes).map_err(io(&path))?;
                }
                _ => {
                    return Err(SimError::BadArgument(format!(
                        "frame {index}: camera {} is not stored as {:?}",
                        cam.name, self.manifest.image_format
                    )));
                }
            }
        }
        Ok(pngs)
    }

    /// Renames the finished temporary folder to `dest` and lists the frame in the manifest.
    fn move_into_place(
        &mut self,
        tmp: tempfile::TempDir,
        dest: PathBuf,
        entry: FrameEntry,
    ) -> Result<(), SimError> {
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
        self.manifest.frames.push(entry);
        self.write_manifest()
    }
}

/// A PNG to encode: path, width, height, colour type and pixels.
type PngJob<'a> = (PathBuf, usize, usize, image::ExtendedColorType, &'a [u8]);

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

    /// The OSM extract of the dataset, if it has one.
    pub fn osm_path(&self) -> Option<PathBuf> {
        self.manifest.osm_file.as_ref().map(|f| self.dir.join(f))
    }

    /// Which of divider, ped_crossing, boundary the ground truth labels.
    pub fn labelled(&self) -> [bool; 3] {
        match &self.manifest.labelled_classes {
            None => [true; 3],
            Some(list) => [
                ElementClass::Divider,
                ElementClass::PedCrossing,
                ElementClass::Boundary,
            ]
            .map(|c| list.contains(&c)),
        }
    }

    /// The dataset folder.
    pub fn dir(&self) -> &Path {
        &self.dir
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
        Ok(self.load(k)?.frame)
    }

    /// Reads the `k`-th frame with its calibration and metadata.
    pub fn load(&self, k: usize) -> Result<LoadedFrame, SimError> {
        let fdir = self.frame_dir(k)?;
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
        let gt = read_gt(&fdir.join("gt.png"), &grid)?;
        let drivable = read_drivable(&fdir.join(DRIVABLE_FILE), &grid)?;
        let rig = self.frame_rig(&fdir)?;
        let (images, pv) = self.read_images(&fdir, &rig, &meta)?;
        let frame = SimFrame {
            index: meta.index,
            stamp_s: meta.stamp_s,
            pose: meta.pose,
            gps: meta.gps,
            images,
            grid,
            gt,
            elements: polys.elements,
            perspective_gt: pv,
            drivable,
        };
        Ok(LoadedFrame { frame, rig, meta })
    }

    /// The folder of the `k`-th frame, refused when the manifest points outside the dataset.
    fn frame_dir(&self, k: usize) -> Result<PathBuf, SimError> {
        let entry = self.manifest.frames.get(k).ok_or_else(|| {
            SimError::BadArgument(format!(
                "frame {k} not in {} ({} frames)",
                self.dir.display(),
                self.len()
            ))
        })?;
        if entry.dir.split('/').any(|part| part == "..") || Path::new(&entry.dir).is_absolute() {
            return Err(SimError::Format {
                path: self.dir.join("manifest.json"),
                reason: format!("frame folder {:?} is outside the dataset", entry.dir),
            });
        }
        Ok(self.dir.join(&entry.dir))
    }

    /// The calibration of the frame in `fdir`: its own, checked against the manifest's
    /// cameras, or the dataset's.
    fn frame_rig(&self, fdir: &Path) -> Result<Rig, SimError> {
        if !self.manifest.per_frame_calibration {
            return Ok(self.rig.clone());
        }
        let p = fdir.join(FRAME_CALIBRATION_FILE);
        let rig = Rig::load(&p)?;
        let names: Vec<&str> = rig.cameras.iter().map(|c| c.model.name.as_str()).collect();
        let want: Vec<&str> = self
            .manifest
            .cameras
            .iter()
            .map(|c| c.name.as_str())
            .collect();
        if names != want {
            return Err(SimError::Format {
                path: p,
                reason: format!("cameras {names:?} are not the manifest's {want:?}"),
            });
        }
        Ok(rig)
    }

    /// The camera images of the frame in `fdir` and, when stored, their perspective ground
    /// truth, each checked against the calibration's image size.
    fn read_images(
        &self,
        fdir: &Path,
        rig: &Rig,
        meta: &FrameMeta,
    ) -> Result<(Vec<CameraImage>, Vec<Vec<u8>>), SimError> {
        let (format, ext) = match self.manifest.image_format {
            ImageFileFormat::Png => (image::ImageFormat::Png, "png"),
            ImageFileFormat::Jpeg => (image::ImageFormat::Jpeg, "jpg"),
        };
        let mut images = Vec::new();
        let mut pv = Vec::new();
        for (i, cam) in self.manifest.cameras.iter().enumerate() {
            let ip = fdir.join("images").join(format!("{}.{ext}", cam.name));
            let im = read_image(&ip, format)?.into_rgb8();
            let (w, h) = (im.width(), im.height());
            if let Some(rc) = rig.cameras.get(i)
                && (rc.model.width, rc.model.height) != (w, h)
            {
                return Err(SimError::Format {
                    path: ip,
                    reason: format!(
                        "{w}×{h} is not the calibration's {}×{}",
                        rc.model.width, rc.model.height
                    ),
                });
            }
            if self.manifest.pv_gt {
                let pp = fdir.join("pv_gt").join(format!("{}.png", cam.name));
                let p = read_png(&pp)?.into_luma8();
                if (p.width(), p.height()) != (w, h) {
                    return Err(SimError::Format {
                        path: pp,
                        reason: format!("{}×{} is not the image's {w}×{h}", p.width(), p.height()),
                    });
                }
                pv.push(p.into_raw());
            }
            images.push(CameraImage {
                name: cam.name.clone(),
                width: w as usize,
                height: h as usize,
                rgb: im.into_raw(),
                dropped: meta.dropped.get(i).copied().unwrap_or(false),
            });
        }
        Ok((images, pv))
    }
}

/// The BEV ground truth in `gt_path`, checked against `grid` and the class ids.
fn read_gt(gt_path: &Path, grid: &BevGrid) -> Result<Vec<u8>, SimError> {
    read_plane(
        gt_path,
        grid,
        |v| v <= 3 || v == GT_UNLABELLED,
        || format!("a class id 0–3 nor {GT_UNLABELLED}"),
    )
}

/// The drivable area in `path` (empty when the frame has none), checked against `grid` and
/// the values 0, 1 and [`DRIVABLE_UNKNOWN`].
fn read_drivable(path: &Path, grid: &BevGrid) -> Result<Vec<u8>, SimError> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    read_plane(
        path,
        grid,
        |v| v <= 1 || v == DRIVABLE_UNKNOWN,
        || format!("0, 1 nor {DRIVABLE_UNKNOWN}"),
    )
}

/// An L8 grid plane in `path`, checked against `grid`'s size and, per cell, `valid` (the
/// error says the value is neither `allowed()`).
fn read_plane(
    path: &Path,
    grid: &BevGrid,
    valid: impl Fn(u8) -> bool,
    allowed: impl Fn() -> String,
) -> Result<Vec<u8>, SimError> {
    let plane = read_png(path)?.into_luma8();
    if (plane.width() as usize, plane.height() as usize) != (grid.cols, grid.rows) {
        return Err(SimError::Format {
            path: path.to_path_buf(),
            reason: format!(
                "{}×{} is not the grid's {}×{}",
                plane.width(),
                plane.height(),
                grid.cols,
                grid.rows
            ),
        });
    }
    let plane = plane.into_raw();
    if let Some(bad) = plane.iter().find(|&&v| !valid(v)) {
        return Err(SimError::Format {
            path: path.to_path_buf(),
            reason: format!("cell value {bad} is neither {}", allowed()),
        });
    }
    Ok(plane)
}

/// A frame as read back, with what version 2 adds to it.
#[derive(Debug, Clone)]
pub struct LoadedFrame {
    /// Images, ground truth ([`GT_UNLABELLED`] cells kept), pose and fix.
    pub frame: SimFrame,
    /// The calibration of this frame (its own, or the dataset's).
    pub rig: Rig,
    /// `frame.json` as stored.
    pub meta: FrameMeta,
}
