//! nuScenes scenes in: the devkit tables, the six cameras of every key frame, and the map
//! ground truth, as [`RealFrame`]s.
//!
//! Tables read (`<dataroot>/<version>/*.json`): scene, sample, sample_data, calibrated_sensor,
//! ego_pose, sensor, log and map; no other table is needed, and sample_data's `prev`/`next` may
//! be empty. Quaternions are `[w, x, y, z]`; `calibrated_sensor` poses a camera's optical frame
//! in the ego frame, whose origin is on the ground below the rear axle (REP-103 `base_link`);
//! images are undistorted. Every `sample_data` row has the ego pose at its own timestamp, so a
//! camera exposed 40 ms before the newest one is placed where the car was then.
//!
//! Ground truth (HDMapNet/MapTR convention): from the map expansion
//! (`<dataroot>/maps/expansion/<location>.json`) where present — lane and road dividers,
//! crossings, and the outline of the union of road segments and lanes as the boundary — else
//! from the semantic-prior raster that `map.json` names (10 px per metre): its outline is the
//! boundary, the other classes are unlabelled. That raster is one binary layer of drivable area
//! which takes in sidewalks and other paved ground in places (nuScenes describes the semantic
//! prior as drivable area and walkways), so its outline runs at the back of the sidewalk there,
//! not at the kerb the renderer's and OpenLane's boundaries follow; the conversion says so when
//! it falls back to it. The raster PNGs are huge (boston-seaport: 29795×21181), so only
//! the rows and columns around the scene are kept while the file is streamed row by row.

use std::collections::HashMap;
use std::fs;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde::Deserialize;

use super::contour::{MapMask, outline};
use super::{
    GT_UNLABELLED, Provenance, RealError, RealFrame, RealImage, RealScene, frame_ground_truth,
    gps_of, jpeg_size, pose2_of,
};
use crate::classes::ElementClass;
use crate::geometry::{CameraModel, Distortion, Rig, RigCamera};
use crate::grid::BevGrid;
use crate::osm::LatLon;
use crate::sim::{DRIVABLE_UNKNOWN, MapElement};

/// The six cameras in the order of the shipped nuScenes rig (`params/rigs/nuscenes.yaml`).
pub const CAMERAS: [&str; 6] = [
    "CAM_FRONT_LEFT",
    "CAM_FRONT",
    "CAM_FRONT_RIGHT",
    "CAM_BACK_LEFT",
    "CAM_BACK",
    "CAM_BACK_RIGHT",
];

/// Attribution and licence of nuScenes data.
pub const LICENCE: &str = "nuScenes (Motional), CC BY-NC-SA 4.0";

/// Geodetic origins of the nuScenes map locations (from the devkit): global x is east and
/// y north of these, in metres.
pub const LOCATIONS: [(&str, f64, f64); 4] = [
    ("boston-seaport", 42.336849169438615, -71.05785369873047),
    ("singapore-onenorth", 1.2882100868743724, 103.78475189208984),
    (
        "singapore-hollandvillage",
        1.2993652317780957,
        103.78217697143555,
    ),
    (
        "singapore-queenstown",
        1.2782562240223188,
        103.76741409301758,
    ),
];

/// What a user scoring against a semantic-prior raster's outline needs to know of it, said
/// wherever the conversion names that truth.
const RASTER_CAVEAT: &str = "its drivable area takes in sidewalks and other paved ground in places";

/// Pixels per metre of the semantic-prior rasters.
const RASTER_PX_PER_M: f64 = 10.0;
/// Half-size of the map window drawn around the ego per frame: the grid's corners reach
/// 33.5 m from the ego, and the outline is traced beyond what is kept.
const WINDOW_RADIUS_M: f64 = 40.0;
/// Resolution of the drivable-area mask whose outline is the boundary.
const MASK_RES_M: f64 = 0.1;
/// Outline simplification tolerance (well under a 0.15 m cell).
const OUTLINE_TOLERANCE_M: f64 = 0.05;

#[derive(Debug, Clone, Deserialize)]
struct SceneRow {
    token: String,
    log_token: String,
    first_sample_token: String,
    name: String,
}

#[derive(Debug, Clone, Deserialize)]
struct SampleRow {
    token: String,
    timestamp: i64,
    #[serde(default)]
    next: String,
    scene_token: String,
}

#[derive(Debug, Clone, Deserialize)]
struct SampleDataRow {
    sample_token: String,
    ego_pose_token: String,
    calibrated_sensor_token: String,
    timestamp: i64,
    #[serde(default)]
    is_key_frame: bool,
    #[serde(default)]
    width: u32,
    #[serde(default)]
    height: u32,
    filename: String,
}

#[derive(Debug, Clone, Deserialize)]
struct CalibratedSensorRow {
    token: String,
    sensor_token: String,
    translation: [f64; 3],
    rotation: [f64; 4],
    #[serde(default)]
    camera_intrinsic: Vec<Vec<f64>>,
}

#[derive(Debug, Clone, Deserialize)]
struct EgoPoseRow {
    token: String,
    translation: [f64; 3],
    rotation: [f64; 4],
}

#[derive(Debug, Clone, Deserialize)]
struct SensorRow {
    token: String,
    channel: String,
    #[serde(default)]
    modality: String,
}

#[derive(Debug, Clone, Deserialize)]
struct LogRow {
    token: String,
    location: String,
}

#[derive(Debug, Clone, Deserialize)]
struct MapRow {
    #[serde(default)]
    category: String,
    filename: String,
    #[serde(default)]
    log_tokens: Vec<String>,
}

/// The eight devkit tables of one version.
#[derive(Debug, Clone)]
pub struct Tables {
    root: PathBuf,
    version: String,
    scenes: Vec<SceneRow>,
    samples: HashMap<String, SampleRow>,
    sample_data: Vec<SampleDataRow>,
    calibrated: HashMap<String, CalibratedSensorRow>,
    ego: HashMap<String, EgoPoseRow>,
    sensors: HashMap<String, SensorRow>,
    logs: HashMap<String, LogRow>,
    maps: Vec<MapRow>,
}

fn read_table<T: serde::de::DeserializeOwned>(dir: &Path, name: &str) -> Result<Vec<T>, RealError> {
    let path = dir.join(format!("{name}.json"));
    if !path.is_file() {
        return Err(RealError::Missing(format!(
            "nuScenes table {name} is missing: no file {}",
            path.display()
        )));
    }
    let text = fs::read_to_string(&path).map_err(|source| RealError::Io {
        path: path.clone(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| RealError::format(&path, e.to_string()))
}

fn by_token<T>(rows: Vec<T>, token: impl Fn(&T) -> String) -> HashMap<String, T> {
    rows.into_iter().map(|r| (token(&r), r)).collect()
}

impl Tables {
    /// Reads `<dataroot>/<version>/`'s eight tables.
    pub fn load(dataroot: &Path, version: &str) -> Result<Self, RealError> {
        if version.is_empty() || version.contains(['/', '\\']) || version.starts_with('.') {
            return Err(RealError::BadArgument(format!(
                "--version {version:?} is not a nuScenes version name (v1.0-trainval, v1.0-mini, …)"
            )));
        }
        let dir = dataroot.join(version);
        if !dir.is_dir() {
            return Err(RealError::Missing(format!(
                "no nuScenes tables for version {version}: {} is not a folder",
                dir.display()
            )));
        }
        Ok(Self {
            root: dataroot.to_path_buf(),
            version: version.to_string(),
            scenes: read_table(&dir, "scene")?,
            samples: by_token(read_table::<SampleRow>(&dir, "sample")?, |r| {
                r.token.clone()
            }),
            sample_data: read_table(&dir, "sample_data")?,
            calibrated: by_token(
                read_table::<CalibratedSensorRow>(&dir, "calibrated_sensor")?,
                |r| r.token.clone(),
            ),
            ego: by_token(read_table::<EgoPoseRow>(&dir, "ego_pose")?, |r| {
                r.token.clone()
            }),
            sensors: by_token(read_table::<SensorRow>(&dir, "sensor")?, |r| {
                r.token.clone()
            }),
            logs: by_token(read_table::<LogRow>(&dir, "log")?, |r| r.token.clone()),
            maps: read_table(&dir, "map")?,
        })
    }

    /// Scene names in table order.
    pub fn scene_names(&self) -> Vec<String> {
        self.scenes.iter().map(|s| s.name.clone()).collect()
    }

    fn table_path(&self, name: &str) -> PathBuf {
        self.root.join(&self.version).join(format!("{name}.json"))
    }

    fn scene(&self, name: &str) -> Result<&SceneRow, RealError> {
        self.scenes.iter().find(|s| s.name == name).ok_or_else(|| {
            let names = self.scene_names();
            let mut known = names.iter().take(8).cloned().collect::<Vec<_>>().join(", ");
            if names.len() > 8 {
                known.push_str(&format!(", … ({} in all)", names.len()));
            }
            RealError::UnknownScene {
                name: name.to_string(),
                source_name: self.table_path("scene").display().to_string(),
                known,
            }
        })
    }

    /// The scene's samples in time order: the `next` chain from its first sample, or, where
    /// the chain breaks, the scene's samples sorted by timestamp.
    fn scene_samples(&self, scene: &SceneRow) -> Vec<&SampleRow> {
        let mut chain = Vec::new();
        let mut token = scene.first_sample_token.as_str();
        while let Some(s) = self.samples.get(token) {
            if s.scene_token != scene.token || chain.len() > self.samples.len() {
                break;
            }
            chain.push(s);
            token = s.next.as_str();
        }
        let all = self
            .samples
            .values()
            .filter(|s| s.scene_token == scene.token)
            .count();
        if chain.len() == all {
            return chain;
        }
        let mut v: Vec<&SampleRow> = self
            .samples
            .values()
            .filter(|s| s.scene_token == scene.token)
            .collect();
        v.sort_by_key(|s| s.timestamp);
        v
    }
}

/// A pose row as an isometry (`[w, x, y, z]` quaternion), or why it cannot be one.
fn isometry(t: [f64; 3], q: [f64; 4], what: &str) -> Result<Isometry3<f64>, String> {
    if t.iter().chain(&q).any(|v| !v.is_finite()) {
        return Err(format!("{what}: non-finite pose"));
    }
    let quat = Quaternion::new(q[0], q[1], q[2], q[3]);
    let n = quat.norm();
    if !(0.5..=1.5).contains(&n) {
        return Err(format!("{what}: rotation {q:?} is not a unit quaternion"));
    }
    Ok(Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_quaternion(quat),
    ))
}

/// The geodetic origin of a nuScenes map location.
pub fn location_origin(location: &str) -> Option<LatLon> {
    LOCATIONS
        .iter()
        .find(|(name, ..)| *name == location)
        .map(|&(_, lat, lon)| LatLon::new(lat, lon))
}

/// One camera of a key frame, resolved through the tables.
struct CameraSample {
    channel: String,
    stamp_ns: i64,
    file: PathBuf,
    width: u32,
    height: u32,
    ego_from_cam: Isometry3<f64>,
    global_from_ego: Isometry3<f64>,
    k: [f64; 9],
}

/// A key frame with its six cameras.
struct KeyFrame {
    cameras: Vec<CameraSample>,
}

/// A scene ready to convert: its frames resolved, every input checked.
pub struct ScenePlan {
    /// Scene name.
    pub name: String,
    /// Map location.
    pub location: String,
    origin: LatLon,
    frames: Vec<KeyFrame>,
    truth: TruthSource,
    provenance: Provenance,
}

impl ScenePlan {
    /// Key frames that will be converted.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether the scene has no complete key frame.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Where the ground truth comes from, in words.
    pub fn truth_source(&self) -> String {
        match &self.truth {
            TruthSource::Expansion { path, .. } => format!("map expansion {}", path.display()),
            TruthSource::Raster { path, .. } => {
                format!(
                    "semantic-prior raster {} (boundary only; {RASTER_CAVEAT})",
                    path.display()
                )
            }
        }
    }
}

/// Resolves scene `name`: its key frames (six cameras each, JPEG headers checked), the map
/// location, and the ground-truth source (cropped around the scene for a raster).
pub fn plan_scene(tables: &Tables, name: &str) -> Result<ScenePlan, RealError> {
    let scene = tables.scene(name)?;
    let log = tables.logs.get(&scene.log_token).ok_or_else(|| {
        RealError::format(
            tables.table_path("log"),
            format!("no log {} (scene {name})", scene.log_token),
        )
    })?;
    let origin = location_origin(&log.location).ok_or_else(|| {
        RealError::format(
            tables.table_path("log"),
            format!(
                "unknown nuScenes location {:?} of scene {name}; known: {}",
                log.location,
                LOCATIONS.map(|l| l.0).join(", ")
            ),
        )
    })?;
    let samples = tables.scene_samples(scene);
    if samples.is_empty() {
        return Err(RealError::Missing(format!(
            "scene {name} has no samples in {}",
            tables.table_path("sample").display()
        )));
    }
    let frames = key_frames(tables, name, &samples)?;
    check_images(&frames)?;
    let centres: Vec<[f64; 2]> = frames
        .iter()
        .flat_map(|f| f.cameras.iter())
        .map(|c| {
            [
                c.global_from_ego.translation.x,
                c.global_from_ego.translation.y,
            ]
        })
        .collect();
    let truth = TruthSource::open(tables, &scene.log_token, &log.location, &centres)?;
    Ok(ScenePlan {
        name: name.to_string(),
        location: log.location.clone(),
        origin,
        frames,
        truth,
        provenance: Provenance {
            dataset: format!("nuScenes {}", tables.version),
            scene: name.to_string(),
            licence: LICENCE.to_string(),
        },
    })
}

/// The key frames of scene `name` among `samples`, those without all six cameras left out.
fn key_frames(
    tables: &Tables,
    name: &str,
    samples: &[&SampleRow],
) -> Result<Vec<KeyFrame>, RealError> {
    let mut by_sample: HashMap<&str, Vec<&SampleDataRow>> = HashMap::new();
    for sd in tables.sample_data.iter().filter(|d| d.is_key_frame) {
        by_sample
            .entry(sd.sample_token.as_str())
            .or_default()
            .push(sd);
    }
    let sd_path = tables.table_path("sample_data");
    let mut frames = Vec::new();
    for s in samples {
        let rows = by_sample.get(s.token.as_str()).cloned().unwrap_or_default();
        let mut cams: Vec<Option<CameraSample>> = (0..CAMERAS.len()).map(|_| None).collect();
        for sd in rows {
            if let Some((slot, sample)) = camera_sample(tables, sd, &sd_path)? {
                cams[slot] = Some(sample);
            }
        }
        if cams.iter().any(Option::is_none) {
            let missing: Vec<&str> = CAMERAS
                .iter()
                .zip(&cams)
                .filter(|(_, c)| c.is_none())
                .map(|(n, _)| *n)
                .collect();
            tracing::warn!(
                "scene {name}: sample {} lacks key frames of {missing:?}; left out",
                s.token
            );
            continue;
        }
        frames.push(KeyFrame {
            cameras: cams.into_iter().flatten().collect(),
        });
    }
    if frames.is_empty() {
        return Err(RealError::Missing(format!(
            "scene {name} has no key frame with all six cameras in {}",
            sd_path.display()
        )));
    }
    Ok(frames)
}

/// The camera image of `sd` with its calibration and pose, and its slot in [`CAMERAS`];
/// `None` for a sensor that is not one of the six cameras.
fn camera_sample(
    tables: &Tables,
    sd: &SampleDataRow,
    sd_path: &Path,
) -> Result<Option<(usize, CameraSample)>, RealError> {
    let cs = tables
        .calibrated
        .get(&sd.calibrated_sensor_token)
        .ok_or_else(|| {
            RealError::format(
                sd_path,
                format!(
                    "calibrated_sensor {} is not in the table",
                    sd.calibrated_sensor_token
                ),
            )
        })?;
    let sensor = tables.sensors.get(&cs.sensor_token).ok_or_else(|| {
        RealError::format(
            tables.table_path("sensor"),
            format!("no sensor {}", cs.sensor_token),
        )
    })?;
    let Some(slot) = CAMERAS.iter().position(|c| *c == sensor.channel) else {
        return Ok(None);
    };
    if !sensor.modality.is_empty() && sensor.modality != "camera" {
        return Ok(None);
    }
    let ego = tables.ego.get(&sd.ego_pose_token).ok_or_else(|| {
        RealError::format(
            tables.table_path("ego_pose"),
            format!("no ego_pose {} ({})", sd.ego_pose_token, sd.filename),
        )
    })?;
    let ki = &cs.camera_intrinsic;
    if ki.len() != 3 || ki.iter().any(|r| r.len() != 3) {
        return Err(RealError::format(
            tables.table_path("calibrated_sensor"),
            format!("{}: camera_intrinsic is not 3×3", cs.token),
        ));
    }
    let k = [
        ki[0][0], ki[0][1], ki[0][2], ki[1][0], ki[1][1], ki[1][2], ki[2][0], ki[2][1], ki[2][2],
    ];
    let ego_from_cam = isometry(cs.translation, cs.rotation, &cs.token)
        .map_err(|r| RealError::format(tables.table_path("calibrated_sensor"), r))?;
    let global_from_ego = isometry(ego.translation, ego.rotation, &ego.token)
        .map_err(|r| RealError::format(tables.table_path("ego_pose"), r))?;
    if sd.filename.split('/').any(|p| p == "..") || Path::new(&sd.filename).is_absolute() {
        return Err(RealError::format(
            sd_path,
            format!("file name {:?} leaves the dataroot", sd.filename),
        ));
    }
    let stamp_ns = sd.timestamp.checked_mul(1000).ok_or_else(|| {
        RealError::format(sd_path, format!("timestamp {} overflows", sd.timestamp))
    })?;
    Ok(Some((
        slot,
        CameraSample {
            channel: sensor.channel.clone(),
            stamp_ns,
            file: tables.root.join(&sd.filename),
            width: sd.width,
            height: sd.height,
            ego_from_cam,
            global_from_ego,
            k,
        },
    )))
}

/// Checks that every image is there and is a JPEG of the size the table says, before
/// anything is written.
fn check_images(frames: &[KeyFrame]) -> Result<(), RealError> {
    for f in frames {
        for c in &f.cameras {
            let bytes = read_file(&c.file)?;
            let (w, h) = jpeg_size(&bytes).map_err(|r| RealError::format(&c.file, r))?;
            if (c.width, c.height) != (0, 0) && (w, h) != (c.width, c.height) {
                return Err(RealError::format(
                    &c.file,
                    format!("{w}×{h} JPEG, the table says {}×{}", c.width, c.height),
                ));
            }
        }
    }
    Ok(())
}

fn read_file(path: &Path) -> Result<Vec<u8>, RealError> {
    fs::read(path).map_err(|source| RealError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Where a scene's ground truth comes from.
enum TruthSource {
    /// The vector map expansion: every class labelled.
    Expansion {
        path: PathBuf,
        map: Box<ExpansionMap>,
    },
    /// The semantic-prior raster (drivable area, and walkways in places), cropped around the
    /// scene: boundary only.
    Raster { path: PathBuf, crop: RasterCrop },
}

impl TruthSource {
    fn open(
        tables: &Tables,
        log_token: &str,
        location: &str,
        centres: &[[f64; 2]],
    ) -> Result<Self, RealError> {
        let expansion = tables
            .root
            .join("maps")
            .join("expansion")
            .join(format!("{location}.json"));
        if expansion.is_file() {
            let map = ExpansionMap::load(&expansion)?;
            return Ok(Self::Expansion {
                path: expansion,
                map: Box::new(map),
            });
        }
        let row = tables
            .maps
            .iter()
            .find(|m| {
                m.log_tokens.iter().any(|t| t == log_token)
                    && (m.category.is_empty() || m.category == "semantic_prior")
            })
            .ok_or_else(|| {
                RealError::Missing(format!(
                    "no map for log {log_token}: neither {} nor a semantic_prior row of {}",
                    expansion.display(),
                    tables.table_path("map").display()
                ))
            })?;
        if row.filename.split('/').any(|p| p == "..") || Path::new(&row.filename).is_absolute() {
            return Err(RealError::format(
                tables.table_path("map"),
                format!("file name {:?} leaves the dataroot", row.filename),
            ));
        }
        let path = tables.root.join(&row.filename);
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for c in centres {
            x0 = x0.min(c[0]);
            y0 = y0.min(c[1]);
            x1 = x1.max(c[0]);
            y1 = y1.max(c[1]);
        }
        let m = WINDOW_RADIUS_M + 1.0;
        let crop = RasterCrop::read(&path, [x0 - m, y0 - m, x1 + m, y1 + m])?;
        // A score against this outline is not a road-edge score where the raster takes in a
        // sidewalk; the user should know which truth the figures rest on.
        tracing::warn!(
            "no map expansion at {}: the boundary is the outline of the semantic-prior raster {} \
             ({RASTER_CAVEAT}), and the other classes are unlabelled",
            expansion.display(),
            path.display()
        );
        Ok(Self::Raster { path, crop })
    }

    fn labelled(&self) -> Vec<ElementClass> {
        match self {
            Self::Expansion { .. } => vec![
                ElementClass::Divider,
                ElementClass::PedCrossing,
                ElementClass::Boundary,
            ],
            Self::Raster { .. } => vec![ElementClass::Boundary],
        }
    }
}

/// The part of a semantic-prior raster around a scene: drivable (1) or not (0) per pixel,
/// rows from south to north, and which part of the crop the raster covers at all.
#[derive(Debug, Clone)]
pub struct RasterCrop {
    /// Global x of the crop's west edge (a pixel edge), metres.
    pub x0: f64,
    /// Global y of the crop's south edge, metres.
    pub y0: f64,
    /// Columns.
    pub cols: usize,
    /// Rows (row 0 south).
    pub rows: usize,
    /// 1 drivable, 0 not, [`GT_UNLABELLED`] outside the raster.
    pub data: Vec<u8>,
}

impl RasterCrop {
    /// Streams the 8-bit grey PNG at `path` row by row and keeps the pixels inside
    /// `[x_min, y_min, x_max, y_max]` (global metres); memory stays the size of the crop.
    pub fn read(path: &Path, bbox: [f64; 4]) -> Result<Self, RealError> {
        let file = fs::File::open(path).map_err(|source| RealError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let bad = |r: String| RealError::format(path, r);
        // Only the row buffer is allocated by the decoder; the crop is ours.
        let decoder =
            png::Decoder::new_with_limits(BufReader::new(file), png::Limits { bytes: 64 << 20 });
        let mut reader = decoder
            .read_info()
            .map_err(|e| bad(format!("PNG header: {e}")))?;
        let info = reader.info();
        let (w, h) = (info.width as usize, info.height as usize);
        if info.interlaced {
            return Err(bad(
                "interlaced PNG: a map raster is expected progressive".into()
            ));
        }
        let (color, depth) = reader.output_color_type();
        let channels = match (color, depth) {
            (png::ColorType::Grayscale, png::BitDepth::Eight) => 1,
            (png::ColorType::GrayscaleAlpha, png::BitDepth::Eight) => 2,
            (png::ColorType::Rgb, png::BitDepth::Eight) => 3,
            (png::ColorType::Rgba, png::BitDepth::Eight) => 4,
            other => return Err(bad(format!("{other:?} PNG: an 8-bit raster is expected"))),
        };
        let px = RASTER_PX_PER_M;
        // Pixel columns [c0, c1) and global rows: raster row r covers
        // y ∈ [(H − r − 1)/10, (H − r)/10).
        let c0 = (bbox[0] * px).floor() as i64;
        let c1 = (bbox[2] * px).ceil() as i64;
        let yr0 = (bbox[1] * px).floor() as i64;
        let yr1 = (bbox[3] * px).ceil() as i64;
        let (cols, rows) = ((c1 - c0).max(1) as usize, (yr1 - yr0).max(1) as usize);
        if cols.saturating_mul(rows) > 400_000_000 {
            return Err(bad(format!("the scene spans {cols}×{rows} raster pixels")));
        }
        let mut data = vec![GT_UNLABELLED; cols * rows];
        // Raster rows needed: r = H − 1 − yr for yr in [yr0, yr1).
        let h_i = h as i64;
        let r_first = (h_i - yr1).max(0);
        let r_last = (h_i - 1 - yr0).min(h_i - 1);
        if r_first <= r_last {
            let mut r = 0i64;
            while r <= r_last {
                let row = reader
                    .next_row()
                    .map_err(|e| bad(format!("PNG row {r}: {e}")))?
                    .ok_or_else(|| bad(format!("PNG ends at row {r} of {h}")))?;
                if r >= r_first {
                    let line = row.data();
                    let yr = h_i - 1 - r;
                    let out_row = (yr - yr0) as usize;
                    for oc in 0..cols {
                        let c = c0 + oc as i64;
                        if c < 0 || c >= w as i64 {
                            continue;
                        }
                        let v = line.get(c as usize * channels).copied().unwrap_or(0);
                        data[out_row * cols + oc] = u8::from(v > 0);
                    }
                }
                r += 1;
            }
        }
        Ok(Self {
            x0: c0 as f64 / px,
            y0: yr0 as f64 / px,
            cols,
            rows,
            data,
        })
    }

    /// The crop's value at global (x, y): 1 drivable, 0 not, [`GT_UNLABELLED`] outside.
    pub fn at(&self, x: f64, y: f64) -> u8 {
        let c = ((x - self.x0) * RASTER_PX_PER_M).floor();
        let r = ((y - self.y0) * RASTER_PX_PER_M).floor();
        if c < 0.0 || r < 0.0 || c >= self.cols as f64 || r >= self.rows as f64 {
            return GT_UNLABELLED;
        }
        self.data[r as usize * self.cols + c as usize]
    }

    /// The drivable mask around (`cx`, `cy`), aligned with the raster's pixels.
    fn window(&self, cx: f64, cy: f64, radius: f64) -> MapMask {
        let res = 1.0 / RASTER_PX_PER_M;
        let x0 = ((cx - radius) * RASTER_PX_PER_M).floor() * res;
        let y0 = ((cy - radius) * RASTER_PX_PER_M).floor() * res;
        let n = (2.0 * radius * RASTER_PX_PER_M).ceil() as usize;
        let mut m = MapMask::new(x0, y0, res, n, n);
        for row in 0..n {
            for col in 0..n {
                let (x, y) = (x0 + (col as f64 + 0.5) * res, y0 + (row as f64 + 0.5) * res);
                m.data[row * n + col] = u8::from(self.at(x, y) == 1);
            }
        }
        m
    }
}

/// The layers of a nuScenes map expansion this conversion uses, resolved to coordinates.
#[derive(Debug, Clone, Default)]
pub struct ExpansionMap {
    /// Lane and road dividers, global metres.
    pub dividers: Vec<Vec<[f64; 2]>>,
    /// Crossing outlines (exterior rings).
    pub crossings: Vec<Vec<[f64; 2]>>,
    /// Road-segment and lane polygons whose union is the drivable road.
    pub road: Vec<Polygon>,
}

/// A polygon in global metres: its exterior ring and its holes.
pub type Polygon = (Vec<[f64; 2]>, Vec<Vec<[f64; 2]>>);

#[derive(Debug, Deserialize)]
struct ExpNode {
    token: String,
    x: f64,
    y: f64,
}

#[derive(Debug, Deserialize)]
struct ExpLine {
    token: String,
    node_tokens: Vec<String>,
}

#[derive(Debug, Deserialize)]
struct ExpHole {
    node_tokens: Vec<String>,
}

#[derive(Debug, Deserialize)]
struct ExpPolygon {
    token: String,
    exterior_node_tokens: Vec<String>,
    #[serde(default)]
    holes: Vec<ExpHole>,
}

#[derive(Debug, Deserialize)]
struct ExpLineRef {
    line_token: String,
}

#[derive(Debug, Deserialize)]
struct ExpPolygonRef {
    polygon_token: String,
}

#[derive(Debug, Deserialize)]
struct ExpansionFile {
    node: Vec<ExpNode>,
    line: Vec<ExpLine>,
    polygon: Vec<ExpPolygon>,
    #[serde(default)]
    lane_divider: Vec<ExpLineRef>,
    #[serde(default)]
    road_divider: Vec<ExpLineRef>,
    #[serde(default)]
    ped_crossing: Vec<ExpPolygonRef>,
    #[serde(default)]
    road_segment: Vec<ExpPolygonRef>,
    #[serde(default)]
    lane: Vec<ExpPolygonRef>,
}

impl ExpansionMap {
    /// Reads a map expansion JSON (the devkit's schema: `node`, `line`, `polygon` and the
    /// layers that refer to them by token).
    pub fn load(path: &Path) -> Result<Self, RealError> {
        let text = fs::read_to_string(path).map_err(|source| RealError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let file: ExpansionFile =
            serde_json::from_str(&text).map_err(|e| RealError::format(path, e.to_string()))?;
        let nodes: HashMap<&str, [f64; 2]> = file
            .node
            .iter()
            .filter(|n| n.x.is_finite() && n.y.is_finite())
            .map(|n| (n.token.as_str(), [n.x, n.y]))
            .collect();
        let pts = |tokens: &[String], what: &str| -> Result<Vec<[f64; 2]>, RealError> {
            tokens
                .iter()
                .map(|t| {
                    nodes.get(t.as_str()).copied().ok_or_else(|| {
                        RealError::format(path, format!("{what} refers to unknown node {t}"))
                    })
                })
                .collect()
        };
        let lines: HashMap<&str, &ExpLine> =
            file.line.iter().map(|l| (l.token.as_str(), l)).collect();
        let polygons: HashMap<&str, &ExpPolygon> =
            file.polygon.iter().map(|p| (p.token.as_str(), p)).collect();
        let line = |t: &str| -> Result<Vec<[f64; 2]>, RealError> {
            let l = lines
                .get(t)
                .ok_or_else(|| RealError::format(path, format!("unknown line {t}")))?;
            pts(&l.node_tokens, &format!("line {t}"))
        };
        let polygon = |t: &str| -> Result<Polygon, RealError> {
            let p = polygons
                .get(t)
                .ok_or_else(|| RealError::format(path, format!("unknown polygon {t}")))?;
            let ext = pts(&p.exterior_node_tokens, &format!("polygon {t}"))?;
            let holes = p
                .holes
                .iter()
                .map(|h| pts(&h.node_tokens, &format!("hole of polygon {t}")))
                .collect::<Result<_, _>>()?;
            Ok((ext, holes))
        };
        let mut map = Self::default();
        for d in file.lane_divider.iter().chain(&file.road_divider) {
            map.dividers.push(line(&d.line_token)?);
        }
        for c in &file.ped_crossing {
            map.crossings.push(polygon(&c.polygon_token)?.0);
        }
        for r in file.road_segment.iter().chain(&file.lane) {
            map.road.push(polygon(&r.polygon_token)?);
        }
        Ok(map)
    }

    /// The map's elements near (`cx`, `cy`) in global metres, the boundary traced from the
    /// union of the road polygons in a window of `radius`.
    fn elements_near(&self, cx: f64, cy: f64, radius: f64) -> Vec<MapElement> {
        // A ring is near when its bounding box meets the window (long lines have far-apart
        // vertices, so a vertex test would miss them).
        let near = |ring: &[[f64; 2]]| {
            let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
            for p in ring {
                x0 = x0.min(p[0]);
                y0 = y0.min(p[1]);
                x1 = x1.max(p[0]);
                y1 = y1.max(p[1]);
            }
            x0 <= cx + radius && x1 >= cx - radius && y0 <= cy + radius && y1 >= cy - radius
        };
        let mut out = Vec::new();
        // Ids stable within the map: index per layer, layers apart.
        for (i, d) in self.dividers.iter().enumerate().filter(|(_, d)| near(d)) {
            out.push(MapElement {
                id: i as u32,
                class: ElementClass::Divider,
                points: d.clone(),
                closed: false,
            });
        }
        for (i, c) in self.crossings.iter().enumerate().filter(|(_, c)| near(c)) {
            out.push(MapElement {
                id: 1_000_000 + i as u32,
                class: ElementClass::PedCrossing,
                points: c.clone(),
                closed: true,
            });
        }
        let mut mask = MapMask::around(cx, cy, radius, MASK_RES_M);
        for (ext, holes) in self.road.iter().filter(|(e, _)| near(e)) {
            mask.fill_polygon(ext, holes);
        }
        for (i, ring) in outline(&mask, OUTLINE_TOLERANCE_M).into_iter().enumerate() {
            out.push(MapElement {
                id: 2_000_000 + i as u32,
                class: ElementClass::Boundary,
                points: ring,
                closed: true,
            });
        }
        out
    }
}

/// Converts a planned scene into frames, handing each to `sink` as it is made.
pub fn convert_scene(
    plan: &ScenePlan,
    grid: &BevGrid,
    mut sink: impl FnMut(&RealScene, RealFrame) -> Result<(), RealError>,
) -> Result<usize, RealError> {
    let scene = RealScene {
        provenance: plan.provenance.clone(),
        rig_name: "nuscenes".into(),
        geo_origin: plan.origin,
        labelled: plan.truth.labelled(),
        grid: *grid,
    };
    for (index, f) in plan.frames.iter().enumerate() {
        let frame = make_frame(plan, &scene, index, f, grid)?;
        sink(&scene, frame)?;
    }
    Ok(plan.frames.len())
}

fn make_frame(
    plan: &ScenePlan,
    scene: &RealScene,
    index: usize,
    f: &KeyFrame,
    grid: &BevGrid,
) -> Result<RealFrame, RealError> {
    // The synchroniser stamps a camera set with its newest image; the ego pose there is that
    // camera's own row.
    let newest = f.cameras.iter().max_by_key(|c| c.stamp_ns).ok_or_else(|| {
        RealError::Missing(format!("frame {index} of {} has no camera", plan.name))
    })?;
    let stamp_ns = newest.stamp_ns;
    let global_from_ref = newest.global_from_ego;
    let ref_inv = global_from_ref.inverse();
    let mut mounted = Vec::with_capacity(f.cameras.len());
    let mut moved = Vec::with_capacity(f.cameras.len());
    let mut images = Vec::with_capacity(f.cameras.len());
    let mut ego_poses = vec![(stamp_ns, global_from_ref)];
    for c in &f.cameras {
        let jpeg = read_file(&c.file)?;
        let (width, height) = jpeg_size(&jpeg).map_err(|r| RealError::format(&c.file, r))?;
        let frame_id = format!("{}_optical_frame", c.channel.to_lowercase());
        let model = CameraModel::new(&c.channel, &frame_id, width, height, &c.k, Distortion::None)?;
        mounted.push(RigCamera {
            model: model.clone(),
            base_link_from_camera: c.ego_from_cam,
        });
        moved.push(RigCamera {
            model,
            base_link_from_camera: ref_inv * c.global_from_ego * c.ego_from_cam,
        });
        if c.stamp_ns != stamp_ns {
            ego_poses.push((c.stamp_ns, c.global_from_ego));
        }
        images.push(RealImage {
            camera: c.channel.clone(),
            stamp_ns: c.stamp_ns,
            jpeg,
            width,
            height,
        });
    }
    ego_poses.sort_by_key(|p| p.0);
    ego_poses.dedup_by_key(|p| p.0);
    let pose = pose2_of(&global_from_ref);
    let (world, labelled_here) = match &plan.truth {
        TruthSource::Expansion { map, .. } => {
            (map.elements_near(pose.x, pose.y, WINDOW_RADIUS_M), None)
        }
        TruthSource::Raster { crop, .. } => {
            let mask = crop.window(pose.x, pose.y, WINDOW_RADIUS_M);
            let world: Vec<MapElement> = outline(&mask, OUTLINE_TOLERANCE_M)
                .into_iter()
                .enumerate()
                .map(|(i, ring)| MapElement {
                    id: i as u32,
                    class: ElementClass::Boundary,
                    points: ring,
                    closed: true,
                })
                .collect();
            (world, Some(crop))
        }
    };
    let (mut gt, elements) = frame_ground_truth(&world, &pose, grid);
    let mut drivable = Vec::new();
    if let Some(crop) = labelled_here {
        // Cells beyond the raster's extent are not labelled at all; the others are the
        // raster's drivable area.
        drivable = vec![DRIVABLE_UNKNOWN; grid.len()];
        let (c, s) = (pose.yaw.cos(), pose.yaw.sin());
        for row in 0..grid.rows {
            for col in 0..grid.cols {
                let (x, y) = grid.cell_center(row, col);
                let (gx, gy) = (pose.x + c * x - s * y, pose.y + s * x + c * y);
                match crop.at(gx, gy) {
                    GT_UNLABELLED => gt[row * grid.cols + col] = GT_UNLABELLED,
                    v => drivable[row * grid.cols + col] = v,
                }
            }
        }
    }
    let rig_of = |cameras| Rig {
        name: "nuscenes".into(),
        source: format!("{} {}, {LICENCE}", plan.provenance.dataset, plan.name),
        cameras,
    };
    Ok(RealFrame {
        index,
        stamp_ns,
        pose,
        gps: gps_of(scene.geo_origin, &pose),
        rig: rig_of(moved),
        mounted: rig_of(mounted),
        ego_poses,
        images,
        gt,
        drivable,
        elements,
    })
}

/// Converts the named scenes (all of the version's when `scenes` is empty) of `dataroot`
/// into datasets under `out` — `out` itself for one scene, `out/<scene>` for several — and,
/// with `bag`, bags likewise; every scene is resolved and checked before any is written.
/// `progress(scene, frame, frames)` is called after each frame.
pub fn convert(
    dataroot: &Path,
    version: &str,
    scenes: &[String],
    out: &Path,
    bag: Option<&Path>,
    mut progress: impl FnMut(&str, usize, usize),
) -> Result<Vec<ConvertedScene>, RealError> {
    let tables = Tables::load(dataroot, version)?;
    let names: Vec<String> = if scenes.is_empty() {
        tables.scene_names()
    } else {
        scenes.to_vec()
    };
    if names.is_empty() {
        return Err(RealError::Missing(format!(
            "{} lists no scene",
            tables.table_path("scene").display()
        )));
    }
    let single = names.len() == 1;
    let target = |base: &Path, name: &str| {
        if single {
            base.to_path_buf()
        } else {
            base.join(name)
        }
    };
    // Resolve every scene (names, tables, images) before writing anything.
    let mut plans = Vec::new();
    for name in &names {
        let plan = plan_scene(&tables, name)?;
        let o = target(out, name);
        if o.exists() {
            return Err(RealError::BadArgument(format!(
                "output folder {} already exists",
                o.display()
            )));
        }
        plans.push(plan);
    }
    let grid = BevGrid::default();
    let mut done = Vec::new();
    for plan in &plans {
        let o = target(out, &plan.name);
        let b = bag.map(|b| target(b, &plan.name));
        let mut writer: Option<super::RealWriter> = None;
        let n = plan.len();
        let frames = convert_scene(plan, &grid, |scene, frame| {
            if writer.is_none() {
                writer = Some(super::RealWriter::create(&o, b.as_deref(), scene, &frame)?);
            }
            if let Some(w) = writer.as_mut() {
                w.write(&frame)?;
            }
            progress(&plan.name, frame.index + 1, n);
            Ok(())
        })?;
        let dataset = match writer {
            Some(w) => w.finish()?,
            None => continue,
        };
        done.push(ConvertedScene {
            name: plan.name.clone(),
            dataset,
            bag: b,
            frames,
            truth: plan.truth_source(),
        });
    }
    Ok(done)
}

/// What [`convert`] wrote for one scene.
#[derive(Debug, Clone)]
pub struct ConvertedScene {
    /// Scene name.
    pub name: String,
    /// The dataset folder.
    pub dataset: PathBuf,
    /// The bag folder, if one was asked for.
    pub bag: Option<PathBuf>,
    /// Frames written.
    pub frames: usize,
    /// Where the ground truth came from.
    pub truth: String,
}
