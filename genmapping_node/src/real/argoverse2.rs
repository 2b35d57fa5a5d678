//! Argoverse 2 sensor logs in: one log folder (`calibration/intrinsics.feather`,
//! `calibration/egovehicle_SE3_sensor.feather`, `city_SE3_egovehicle.feather`,
//! `map/log_map_archive_<log>____<CITY>_city_<n>.json`, `sensors/cameras/<ring camera>/<ns>.jpg`)
//! converted into [`RealFrame`]s of the 7 ring cameras with the vector map's ground truth.
//!
//! Frames and poses follow the project's conventions, not AV2's:
//! - AV2's egovehicle origin is the centre of the rear axle, about 0.33 m above the road
//!   (Argoverse maintainers, argoverse/argoverse-api#286); `base_link` is on the ground below
//!   it, so every `egovehicle` pose is lowered by [`EGO_ORIGIN_HEIGHT_M`].
//! - AV2's city frame is UTM easting/northing minus the UTM coordinates of a per-city origin
//!   (av2-api `av2/geometry/utm.py`), so its axes follow grid north, not true north. The scene's
//!   `map` frame is ENU at the ground below the log's first pose, rotated from the city frame by
//!   the grid convergence there, so GPS fixes and the OSM prior agree with the map.
//! - Feather tables are read through `arrow-ipc` (LZ4 and ZSTD bodies, as pyarrow writes them).

use std::collections::{BTreeMap, HashSet};
use std::fs;
use std::path::{Path, PathBuf};

use arrow_array::cast::AsArray;
use arrow_array::types::{
    Float32Type, Float64Type, Int16Type, Int32Type, Int64Type, TimestampNanosecondType, UInt32Type,
    UInt64Type,
};
use arrow_array::{Array, ArrayRef, RecordBatch};
use arrow_schema::{DataType, SchemaRef, TimeUnit};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;

use super::contour::{MapMask, outline};
use super::{
    Provenance, RealError, RealFrame, RealImage, RealScene, RealWriter, frame_ground_truth, gps_of,
    jpeg_size, pose2_of,
};
use crate::classes::ElementClass;
use crate::geometry::{CameraModel, Distortion, Rig, RigCamera};
use crate::grid::BevGrid;
use crate::osm::LatLon;
use crate::osm::geodesy::EnuFrame;
use crate::sim::MapElement;

/// Source dataset name in the provenance.
pub const DATASET: &str = "Argoverse 2 sensor";
/// Licence and attribution line of converted data.
pub const LICENCE: &str = "Argoverse 2 (Argo AI), CC BY-NC-SA 4.0";
/// Rig name in the manifest.
pub const RIG_NAME: &str = "argoverse2";
/// The 7 ring cameras, in rig order (AV2 sensor names).
pub const RING_CAMERAS: [&str; 7] = [
    "ring_front_center",
    "ring_front_left",
    "ring_front_right",
    "ring_side_left",
    "ring_side_right",
    "ring_rear_left",
    "ring_rear_right",
];
/// Height of AV2's egovehicle origin (rear-axle centre) above the road, metres.
pub const EGO_ORIGIN_HEIGHT_M: f64 = 0.33;
/// Largest time between a frame's ring_front_center image and another camera's, nanoseconds.
pub const MAX_CAMERA_GAP_NS: i64 = 50_000_000;
/// Default time between frames, seconds.
pub const DEFAULT_PERIOD_S: f64 = 0.5;
/// Half-size of the drivable-area mask around the ego, metres (beyond the grid's corners, so
/// the mask border never shows as a boundary inside the grid).
const MASK_RADIUS_M: f64 = 40.0;
/// Pixel size of the drivable-area mask, metres.
const MASK_RES_M: f64 = 0.1;
/// Tolerance of the simplified drivable-area outline, metres.
const OUTLINE_TOLERANCE_M: f64 = 0.05;

/// The cities of Argoverse 2, as log map file names code them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum City {
    /// Austin, Texas.
    Atx,
    /// Detroit (Dearborn), Michigan.
    Dtw,
    /// Miami, Florida.
    Mia,
    /// Palo Alto, California.
    Pao,
    /// Pittsburgh, Pennsylvania.
    Pit,
    /// Washington, DC.
    Wdc,
}

impl City {
    /// Every city.
    pub const ALL: [City; 6] = [
        City::Atx,
        City::Dtw,
        City::Mia,
        City::Pao,
        City::Pit,
        City::Wdc,
    ];

    /// The city of a three-letter code (`PIT`), if it is one.
    pub fn from_code(code: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.code() == code)
    }

    /// The three-letter code.
    pub fn code(self) -> &'static str {
        match self {
            City::Atx => "ATX",
            City::Dtw => "DTW",
            City::Mia => "MIA",
            City::Pao => "PAO",
            City::Pit => "PIT",
            City::Wdc => "WDC",
        }
    }

    /// The WGS84 point whose UTM coordinates are the city frame's origin (the av2 devkit's
    /// `CITY_ORIGIN_LATLONG_DICT`).
    pub fn origin(self) -> LatLon {
        let (lat, lon) = match self {
            City::Atx => (30.27464237939507, -97.7404457407424),
            City::Dtw => (42.29993066912924, -83.17555750783717),
            City::Mia => (25.77452579915163, -80.19656914449405),
            City::Pao => (37.416065, -122.13571963362166),
            City::Pit => (40.44177902989321, -80.01294377242584),
            City::Wdc => (38.889377, -77.0355047439081),
        };
        LatLon {
            lat_deg: lat,
            lon_deg: lon,
        }
    }

    /// The (northern) UTM zone of the city frame (the devkit's `UTM_ZONE_MAP`).
    pub fn utm_zone(self) -> u8 {
        match self {
            City::Atx => 14,
            City::Dtw | City::Mia | City::Pit => 17,
            City::Pao => 10,
            City::Wdc => 18,
        }
    }

    /// The WGS84 position of a city-frame point (x east-ish, y north-ish, metres).
    pub fn to_geodetic(self, x: f64, y: f64) -> LatLon {
        city_geodetic_and_convergence(self, x, y).0
    }
}

/// UTM easting and northing (northern hemisphere) of a WGS84 position, metres: the
/// transverse Mercator projection by Krüger's series to third order in n (mm-accurate within a
/// zone).
pub fn utm_forward(p: LatLon, zone: u8) -> (f64, f64) {
    const A_AXIS: f64 = 6_378_137.0;
    const F: f64 = 1.0 / 298.257_223_563;
    const K0: f64 = 0.9996;
    let n = F / (2.0 - F);
    let a = A_AXIS / (1.0 + n) * (1.0 + n * n / 4.0 + n.powi(4) / 64.0);
    let alpha = [
        n / 2.0 - 2.0 * n * n / 3.0 + 5.0 * n.powi(3) / 16.0,
        13.0 * n * n / 48.0 - 3.0 * n.powi(3) / 5.0,
        61.0 * n.powi(3) / 240.0,
    ];
    let e = (F * (2.0 - F)).sqrt();
    let lon0 = (f64::from(zone) * 6.0 - 183.0).to_radians();
    let phi = p.lat_deg.to_radians();
    let dl = p.lon_deg.to_radians() - lon0;
    let sin_phi = phi.sin();
    let t = (sin_phi.atanh() - e * (e * sin_phi).atanh()).sinh();
    let xi_p = t.atan2(dl.cos());
    let eta_p = (dl.sin() / (1.0 + t * t).sqrt()).atanh();
    let (mut xi, mut eta) = (xi_p, eta_p);
    for (j, al) in alpha.iter().enumerate() {
        let k = 2.0 * (j + 1) as f64;
        xi += al * (k * xi_p).sin() * (k * eta_p).cosh();
        eta += al * (k * xi_p).cos() * (k * eta_p).sinh();
    }
    (500_000.0 + K0 * a * eta, K0 * a * xi)
}

/// The WGS84 position of city point (x, y) and the angle from ENU east to the city's x axis
/// there (the grid convergence, radians), by Newton steps on the forward projection.
fn city_geodetic_and_convergence(city: City, x: f64, y: f64) -> (LatLon, f64) {
    let zone = city.utm_zone();
    let (e0, n0) = utm_forward(city.origin(), zone);
    let target = (e0 + x, n0 + y);
    // Start from the flat-earth guess; each step measures the projection's Jacobian in metres
    // of local ENU, so three steps reach well under a millimetre.
    let mut p = geodetic_at(city.origin(), x, y);
    let mut jac = [[1.0, 0.0], [0.0, 1.0]];
    for _ in 0..4 {
        let here = utm_forward(p, zone);
        let east = utm_forward(geodetic_at(p, 1.0, 0.0), zone);
        let north = utm_forward(geodetic_at(p, 0.0, 1.0), zone);
        jac = [
            [east.0 - here.0, north.0 - here.0],
            [east.1 - here.1, north.1 - here.1],
        ];
        let (de, dn) = (target.0 - here.0, target.1 - here.1);
        let det = jac[0][0] * jac[1][1] - jac[0][1] * jac[1][0];
        let ue = (jac[1][1] * de - jac[0][1] * dn) / det;
        let un = (-jac[1][0] * de + jac[0][0] * dn) / det;
        p = geodetic_at(p, ue, un);
    }
    (p, jac[1][0].atan2(jac[0][0]))
}

/// The WGS84 position `east`, `north` metres from `origin` in its ENU frame.
fn geodetic_at(origin: LatLon, east: f64, north: f64) -> LatLon {
    let (lat, lon, _) = EnuFrame::at(origin).to_geodetic(&Vector3::new(east, north, 0.0));
    LatLon {
        lat_deg: lat,
        lon_deg: lon,
    }
}

/// One Feather (Arrow IPC file) table, read whole.
#[derive(Debug, Clone)]
pub struct FeatherTable {
    path: PathBuf,
    schema: SchemaRef,
    batches: Vec<RecordBatch>,
}

impl FeatherTable {
    /// Reads the table at `path`.
    pub fn read(path: &Path) -> Result<Self, RealError> {
        let file = fs::File::open(path).map_err(|source| RealError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let reader = arrow_ipc::reader::FileReader::try_new_buffered(file, None)
            .map_err(|e| RealError::format(path, format!("not a Feather (Arrow IPC) file: {e}")))?;
        let schema = reader.schema();
        let batches = reader
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| RealError::format(path, format!("bad Feather record batch: {e}")))?;
        Ok(Self {
            path: path.to_path_buf(),
            schema,
            batches,
        })
    }

    /// Number of rows.
    pub fn num_rows(&self) -> usize {
        self.batches.iter().map(RecordBatch::num_rows).sum()
    }

    /// The chunks of column `name`, or a format error naming the columns there are.
    fn chunks(&self, name: &str) -> Result<Vec<&ArrayRef>, RealError> {
        let Ok(index) = self.schema.index_of(name) else {
            let names: Vec<&str> = self
                .schema
                .fields()
                .iter()
                .map(|f| f.name().as_str())
                .collect();
            return Err(RealError::format(
                &self.path,
                format!("no column {name:?} (columns: {})", names.join(", ")),
            ));
        };
        Ok(self.batches.iter().map(|b| b.column(index)).collect())
    }

    fn wrong_type(&self, name: &str, dt: &DataType, want: &str) -> RealError {
        RealError::format(
            &self.path,
            format!("column {name:?} is {dt}, expected {want}"),
        )
    }

    fn check_nulls(&self, name: &str, a: &dyn Array) -> Result<(), RealError> {
        if a.null_count() > 0 {
            return Err(RealError::format(
                &self.path,
                format!("column {name:?} has {} null values", a.null_count()),
            ));
        }
        Ok(())
    }

    /// Column `name` as floats (any float or integer column).
    pub fn f64_column(&self, name: &str) -> Result<Vec<f64>, RealError> {
        let mut out = Vec::with_capacity(self.num_rows());
        for a in self.chunks(name)? {
            self.check_nulls(name, a.as_ref())?;
            match a.data_type() {
                DataType::Float64 => {
                    out.extend(a.as_primitive::<Float64Type>().values().iter().copied())
                }
                DataType::Float32 => out.extend(
                    a.as_primitive::<Float32Type>()
                        .values()
                        .iter()
                        .map(|&v| f64::from(v)),
                ),
                _ => out.extend(self.ints(name, a)?.into_iter().map(|v| v as f64)),
            }
        }
        Ok(out)
    }

    /// Column `name` as integers (any integer column, or nanosecond timestamps).
    pub fn i64_column(&self, name: &str) -> Result<Vec<i64>, RealError> {
        let mut out = Vec::with_capacity(self.num_rows());
        for a in self.chunks(name)? {
            self.check_nulls(name, a.as_ref())?;
            out.extend(self.ints(name, a)?);
        }
        Ok(out)
    }

    fn ints(&self, name: &str, a: &ArrayRef) -> Result<Vec<i64>, RealError> {
        Ok(match a.data_type() {
            DataType::Int64 => a.as_primitive::<Int64Type>().values().to_vec(),
            DataType::Int32 => a
                .as_primitive::<Int32Type>()
                .values()
                .iter()
                .map(|&v| i64::from(v))
                .collect(),
            DataType::Int16 => a
                .as_primitive::<Int16Type>()
                .values()
                .iter()
                .map(|&v| i64::from(v))
                .collect(),
            DataType::UInt32 => a
                .as_primitive::<UInt32Type>()
                .values()
                .iter()
                .map(|&v| i64::from(v))
                .collect(),
            DataType::UInt64 => {
                let mut v = Vec::with_capacity(a.len());
                for &x in a.as_primitive::<UInt64Type>().values() {
                    v.push(i64::try_from(x).map_err(|_| {
                        RealError::format(
                            &self.path,
                            format!("column {name:?}: {x} does not fit in 64-bit signed"),
                        )
                    })?);
                }
                v
            }
            DataType::Timestamp(TimeUnit::Nanosecond, _) => a
                .as_primitive::<TimestampNanosecondType>()
                .values()
                .to_vec(),
            dt => return Err(self.wrong_type(name, dt, "a number")),
        })
    }

    /// Column `name` as strings.
    pub fn str_column(&self, name: &str) -> Result<Vec<String>, RealError> {
        let mut out = Vec::with_capacity(self.num_rows());
        for a in self.chunks(name)? {
            self.check_nulls(name, a.as_ref())?;
            match a.data_type() {
                DataType::Utf8 => {
                    out.extend(a.as_string::<i32>().iter().flatten().map(String::from))
                }
                DataType::LargeUtf8 => {
                    out.extend(a.as_string::<i64>().iter().flatten().map(String::from))
                }
                DataType::Utf8View => {
                    out.extend(a.as_string_view().iter().flatten().map(String::from))
                }
                dt => return Err(self.wrong_type(name, dt, "strings")),
            }
        }
        Ok(out)
    }
}

/// One camera's row of `intrinsics.feather`.
#[derive(Debug, Clone, PartialEq)]
pub struct Intrinsics {
    /// Focal lengths and principal point, pixels.
    pub fx: f64,
    /// Focal length along v, pixels.
    pub fy: f64,
    /// Principal point u, pixels.
    pub cx: f64,
    /// Principal point v, pixels.
    pub cy: f64,
    /// Radial distortion k1, k2, k3.
    pub k: [f64; 3],
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

/// `calibration/intrinsics.feather`: intrinsics by sensor name.
pub fn read_intrinsics(path: &Path) -> Result<BTreeMap<String, Intrinsics>, RealError> {
    let t = FeatherTable::read(path)?;
    let names = t.str_column("sensor_name")?;
    let [fx, fy, cx, cy, k1, k2, k3] =
        ["fx_px", "fy_px", "cx_px", "cy_px", "k1", "k2", "k3"].map(|c| t.f64_column(c));
    let (fx, fy, cx, cy, k1, k2, k3) = (fx?, fy?, cx?, cy?, k1?, k2?, k3?);
    let (h, w) = (t.i64_column("height_px")?, t.i64_column("width_px")?);
    let mut out = BTreeMap::new();
    for (i, name) in names.into_iter().enumerate() {
        let size = |v: i64, what: &str| {
            u32::try_from(v).map_err(|_| {
                RealError::format(path, format!("{name}: {what} {v} is not an image size"))
            })
        };
        out.insert(
            name.clone(),
            Intrinsics {
                fx: fx[i],
                fy: fy[i],
                cx: cx[i],
                cy: cy[i],
                k: [k1[i], k2[i], k3[i]],
                width: size(w[i], "width_px")?,
                height: size(h[i], "height_px")?,
            },
        );
    }
    Ok(out)
}

/// Rows of a pose table (`qw qx qy qz tx_m ty_m tz_m`, scalar-first quaternion) as isometries.
fn read_isometries(t: &FeatherTable) -> Result<Vec<Isometry3<f64>>, RealError> {
    let [qw, qx, qy, qz, tx, ty, tz] =
        ["qw", "qx", "qy", "qz", "tx_m", "ty_m", "tz_m"].map(|c| t.f64_column(c));
    let (qw, qx, qy, qz, tx, ty, tz) = (qw?, qx?, qy?, qz?, tx?, ty?, tz?);
    let mut out = Vec::with_capacity(qw.len());
    for i in 0..qw.len() {
        let q = Quaternion::new(qw[i], qx[i], qy[i], qz[i]);
        let vals = [qw[i], qx[i], qy[i], qz[i], tx[i], ty[i], tz[i]];
        // A quaternion far from unit length is a broken row, not rounding.
        if vals.iter().any(|v| !v.is_finite()) || (q.norm() - 1.0).abs() > 1e-3 {
            return Err(RealError::format(
                &t.path,
                format!("row {i}: pose {vals:?} is not a unit quaternion and a translation"),
            ));
        }
        out.push(Isometry3::from_parts(
            Translation3::new(tx[i], ty[i], tz[i]),
            UnitQuaternion::from_quaternion(q),
        ));
    }
    Ok(out)
}

/// `calibration/egovehicle_SE3_sensor.feather`: each sensor's pose in the egovehicle frame.
pub fn read_extrinsics(path: &Path) -> Result<BTreeMap<String, Isometry3<f64>>, RealError> {
    let t = FeatherTable::read(path)?;
    let names = t.str_column("sensor_name")?;
    let poses = read_isometries(&t)?;
    Ok(names.into_iter().zip(poses).collect())
}

/// The ego poses of a log (`city_SE3_egovehicle.feather`), sorted by stamp.
#[derive(Debug, Clone)]
pub struct PoseTrack {
    stamps: Vec<i64>,
    poses: Vec<Isometry3<f64>>,
}

impl PoseTrack {
    /// Reads `city_SE3_egovehicle.feather`; an empty table is an error.
    pub fn read(path: &Path) -> Result<Self, RealError> {
        let t = FeatherTable::read(path)?;
        let stamps = t.i64_column("timestamp_ns")?;
        let poses = read_isometries(&t)?;
        let mut rows: Vec<(i64, Isometry3<f64>)> = stamps.into_iter().zip(poses).collect();
        if rows.is_empty() {
            return Err(RealError::format(path, "no poses"));
        }
        rows.sort_by_key(|r| r.0);
        // Real logs repeat a row now and then (same stamp, same pose).
        rows.dedup_by_key(|r| r.0);
        Ok(Self {
            stamps: rows.iter().map(|r| r.0).collect(),
            poses: rows.into_iter().map(|r| r.1).collect(),
        })
    }

    /// The first pose (city frame).
    pub fn first(&self) -> Isometry3<f64> {
        self.poses[0]
    }

    /// `city ← egovehicle` at `t`: translation interpolated linearly, rotation by slerp;
    /// `None` outside the table's time range.
    pub fn at(&self, t: i64) -> Option<Isometry3<f64>> {
        let (first, last) = (*self.stamps.first()?, *self.stamps.last()?);
        if t < first || t > last {
            return None;
        }
        let b = self.stamps.partition_point(|&s| s <= t);
        if b == self.stamps.len() {
            return self.poses.last().copied();
        }
        let a = b - 1;
        let u = (t - self.stamps[a]) as f64 / (self.stamps[b] - self.stamps[a]) as f64;
        let (pa, pb) = (&self.poses[a], &self.poses[b]);
        let trans = pa.translation.vector.lerp(&pb.translation.vector, u);
        // q and −q are the same rotation: interpolate along the shorter arc.
        let qb = if pa.rotation.coords.dot(&pb.rotation.coords) < 0.0 {
            UnitQuaternion::new_unchecked(-pb.rotation.into_inner())
        } else {
            pb.rotation
        };
        let rot = pa.rotation.try_slerp(&qb, u, 1e-12).unwrap_or(pa.rotation);
        Some(Isometry3::from_parts(Translation3::from(trans), rot))
    }
}

#[derive(Debug, Deserialize)]
struct JsonPoint {
    x: f64,
    y: f64,
}

#[derive(Debug, Deserialize)]
struct JsonLane {
    left_lane_boundary: Vec<JsonPoint>,
    right_lane_boundary: Vec<JsonPoint>,
    left_lane_mark_type: String,
    right_lane_mark_type: String,
}

#[derive(Debug, Deserialize)]
struct JsonArea {
    area_boundary: Vec<JsonPoint>,
}

#[derive(Debug, Deserialize)]
struct JsonCrossing {
    edge1: Vec<JsonPoint>,
    edge2: Vec<JsonPoint>,
}

#[derive(Debug, Deserialize)]
struct JsonMap {
    lane_segments: BTreeMap<String, JsonLane>,
    drivable_areas: BTreeMap<String, JsonArea>,
    pedestrian_crossings: BTreeMap<String, JsonCrossing>,
}

/// A log's vector map in the city frame (2-D).
#[derive(Debug, Clone, Default)]
pub struct VectorMap {
    /// Painted lane boundaries (mark type not `NONE`), each once.
    pub dividers: Vec<Vec<[f64; 2]>>,
    /// Crossing outlines: edge1 then edge2 reversed (closed).
    pub crossings: Vec<Vec<[f64; 2]>>,
    /// Drivable-area polygons.
    pub drivable: Vec<Vec<[f64; 2]>>,
}

/// The log map JSON of `map_dir` and its city (from the file name).
pub fn find_map(map_dir: &Path) -> Result<(PathBuf, City), RealError> {
    let entries = fs::read_dir(map_dir).map_err(|source| RealError::Io {
        path: map_dir.to_path_buf(),
        source,
    })?;
    let mut found: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("log_map_archive_") && n.ends_with(".json"))
        })
        .collect();
    found.sort();
    let path = match found.as_slice() {
        [one] => one.clone(),
        [] => {
            return Err(RealError::Missing(format!(
                "no log_map_archive_*.json in {}",
                map_dir.display()
            )));
        }
        more => {
            return Err(RealError::format(
                map_dir,
                format!("{} log map files, expected one", more.len()),
            ));
        }
    };
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or_default();
    let code = name
        .strip_suffix(".json")
        .and_then(|s| s.rsplit_once("____"))
        .and_then(|(_, rest)| rest.split_once("_city_"))
        .map(|(code, _)| code)
        .ok_or_else(|| {
            RealError::format(
                &path,
                "file name is not log_map_archive_<log>____<CITY>_city_<n>.json",
            )
        })?;
    let city = City::from_code(code).ok_or_else(|| {
        let known: Vec<&str> = City::ALL.iter().map(|c| c.code()).collect();
        RealError::format(
            &path,
            format!("unknown city code {code:?} (known: {})", known.join(", ")),
        )
    })?;
    Ok((path, city))
}

/// Reads a log map JSON.
pub fn read_map(path: &Path) -> Result<VectorMap, RealError> {
    let text = fs::read_to_string(path).map_err(|source| RealError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let json: JsonMap = serde_json::from_str(&text)
        .map_err(|e| RealError::format(path, format!("not an AV2 vector map: {e}")))?;
    let xy = |pts: &[JsonPoint]| -> Vec<[f64; 2]> { pts.iter().map(|p| [p.x, p.y]).collect() };
    let mut map = VectorMap::default();
    // Neighbouring segments share a boundary (same points, in either order): draw it once.
    let mut seen: HashSet<Vec<[i64; 2]>> = HashSet::new();
    for lane in json.lane_segments.values() {
        for (pts, mark) in [
            (&lane.left_lane_boundary, &lane.left_lane_mark_type),
            (&lane.right_lane_boundary, &lane.right_lane_mark_type),
        ] {
            if mark == "NONE" || pts.len() < 2 {
                continue;
            }
            let line = xy(pts);
            // Centimetres: the map's own quantisation.
            let key: Vec<[i64; 2]> = line
                .iter()
                .map(|p| [(p[0] * 100.0).round() as i64, (p[1] * 100.0).round() as i64])
                .collect();
            let mut rev = key.clone();
            rev.reverse();
            if seen.insert(key.clone().min(rev)) {
                map.dividers.push(line);
            }
        }
    }
    for (id, c) in &json.pedestrian_crossings {
        if c.edge1.len() < 2 || c.edge2.len() < 2 {
            tracing::warn!(crossing = %id, file = %path.display(), "pedestrian crossing without two edges: left out");
            continue;
        }
        let mut ring = xy(&c.edge1);
        ring.extend(xy(&c.edge2).into_iter().rev());
        map.crossings.push(ring);
    }
    for a in json.drivable_areas.values() {
        if a.area_boundary.len() >= 3 {
            map.drivable.push(xy(&a.area_boundary));
        }
    }
    Ok(map)
}

/// The images of one camera, sorted by stamp (`<stamp_ns>.jpg`).
pub fn camera_images(log: &Path, camera: &str) -> Result<Vec<(i64, PathBuf)>, RealError> {
    let dir = log.join("sensors").join("cameras").join(camera);
    let entries = fs::read_dir(&dir).map_err(|source| RealError::Io {
        path: dir.clone(),
        source,
    })?;
    let mut out = Vec::new();
    for e in entries.filter_map(Result::ok) {
        let p = e.path();
        let stamp = p
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(|n| n.strip_suffix(".jpg"))
            .and_then(|s| s.parse::<i64>().ok());
        if let Some(s) = stamp {
            out.push((s, p));
        }
    }
    out.sort();
    Ok(out)
}

/// The image of `list` nearest to `t`.
fn nearest(list: &[(i64, PathBuf)], t: i64) -> Option<&(i64, PathBuf)> {
    let i = list.partition_point(|(s, _)| *s < t);
    [i.checked_sub(1), Some(i)]
        .into_iter()
        .flatten()
        .filter_map(|k| list.get(k))
        .min_by_key(|(s, _)| (s - t).abs())
}

/// One frame to convert: an image per ring camera (rig order) and their poses.
#[derive(Debug, Clone)]
struct PlannedFrame {
    images: Vec<(i64, PathBuf)>,
    stamp_ns: i64,
    /// `city ← egovehicle` per image, then at `stamp_ns`.
    city_from_ego: Vec<Isometry3<f64>>,
    city_at_stamp: Isometry3<f64>,
}

/// Everything read and checked from a log before anything is written.
#[derive(Debug, Clone)]
pub struct LogPlan {
    log_id: String,
    city: City,
    geo_origin: LatLon,
    /// `map ← city`.
    map_from_city: Isometry3<f64>,
    /// Cameras as mounted, `base_link ← camera`, rig order.
    mounted: Rig,
    frames: Vec<PlannedFrame>,
    /// Dividers and crossings in `map`, with ids.
    lines: Vec<MapElement>,
    /// Drivable-area polygons in `map` with their bounding boxes.
    drivable: Vec<(Vec<[f64; 2]>, [f64; 4])>,
}

impl LogPlan {
    /// Frames that will be written.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether no frame survived the checks.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The log id (the folder name).
    pub fn log_id(&self) -> &str {
        &self.log_id
    }

    /// The city of the log.
    pub fn city(&self) -> City {
        self.city
    }

    /// The cameras as mounted (`base_link ← camera`).
    pub fn mounted(&self) -> &Rig {
        &self.mounted
    }

    /// The scene description for the writer.
    pub fn scene(&self) -> RealScene {
        RealScene {
            provenance: Provenance {
                dataset: DATASET.into(),
                scene: self.log_id.clone(),
                licence: LICENCE.into(),
            },
            rig_name: RIG_NAME.into(),
            geo_origin: self.geo_origin,
            labelled: vec![
                ElementClass::Divider,
                ElementClass::PedCrossing,
                ElementClass::Boundary,
            ],
            grid: BevGrid::default(),
        }
    }
}

/// `egovehicle ← base_link`: base_link is on the road below the rear axle.
fn ego_from_base() -> Isometry3<f64> {
    Isometry3::translation(0.0, 0.0, -EGO_ORIGIN_HEIGHT_M)
}

/// Reads and checks a whole log (tables, map, every selected image's header) into a plan of
/// frames `period_s` apart.
pub fn plan_log(log: &Path, period_s: f64) -> Result<LogPlan, RealError> {
    if !(period_s.is_finite() && period_s > 0.0) {
        return Err(RealError::BadArgument(format!(
            "--period {period_s} must be a positive number of seconds"
        )));
    }
    if !log.is_dir() {
        return Err(RealError::Missing(format!(
            "log folder {} does not exist",
            log.display()
        )));
    }
    let log_id = log
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("log")
        .to_string();
    let calib = log.join("calibration");
    let intrinsics_path = calib.join("intrinsics.feather");
    let extrinsics_path = calib.join("egovehicle_SE3_sensor.feather");
    let intrinsics = read_intrinsics(&intrinsics_path)?;
    let extrinsics = read_extrinsics(&extrinsics_path)?;
    let poses = PoseTrack::read(&log.join("city_SE3_egovehicle.feather"))?;
    let (map_path, city) = find_map(&log.join("map"))?;
    let vector_map = read_map(&map_path)?;
    let mounted = ring_rig(
        (&intrinsics, &intrinsics_path),
        (&extrinsics, &extrinsics_path),
    )?;

    // The map frame: ENU at the road below the first pose.
    let first = poses.first();
    let p0 = first.translation.vector;
    let (geo_origin, convergence) = city_geodetic_and_convergence(city, p0.x, p0.y);
    let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -convergence);
    let ground0 = Vector3::new(p0.x, p0.y, p0.z - EGO_ORIGIN_HEIGHT_M);
    let map_from_city = Isometry3::from_parts(Translation3::from(-(rot * ground0)), rot);

    let lists: Vec<Vec<(i64, PathBuf)>> = RING_CAMERAS
        .iter()
        .map(|c| camera_images(log, c))
        .collect::<Result<_, _>>()?;
    let reference = &lists[0];
    if reference.is_empty() {
        return Err(RealError::Missing(format!(
            "no {} images in {}",
            RING_CAMERAS[0],
            log.join("sensors/cameras").join(RING_CAMERAS[0]).display()
        )));
    }
    let frames: Vec<PlannedFrame> = pick_stamps(reference, period_s)
        .into_iter()
        .filter_map(|t| plan_frame(t, &lists, &poses))
        .collect();
    if frames.is_empty() {
        return Err(RealError::Missing(format!(
            "no frame of {} has all 7 ring cameras within 50 ms and a pose",
            log.display()
        )));
    }
    // Every image's header now, so a bad file stops the conversion before anything is written.
    for f in &frames {
        for ((_, path), cam) in f.images.iter().zip(&mounted.cameras) {
            let bytes = read_file(path)?;
            check_size(path, &bytes, &cam.model)?;
        }
    }
    let (lines, drivable) = map_in_frame(&vector_map, &map_from_city);
    Ok(LogPlan {
        log_id,
        city,
        geo_origin,
        map_from_city,
        mounted,
        frames,
        lines,
        drivable,
    })
}

/// The ring cameras as mounted, from the intrinsics and extrinsics tables (each with the
/// path it was read from, for errors).
fn ring_rig(
    (intrinsics, intrinsics_path): (&BTreeMap<String, Intrinsics>, &Path),
    (extrinsics, extrinsics_path): (&BTreeMap<String, Isometry3<f64>>, &Path),
) -> Result<Rig, RealError> {
    let mut cameras = Vec::with_capacity(RING_CAMERAS.len());
    for name in RING_CAMERAS {
        let k = intrinsics.get(name).ok_or_else(|| {
            RealError::format(intrinsics_path, format!("no row for camera {name}"))
        })?;
        let ego_from_cam = extrinsics.get(name).ok_or_else(|| {
            RealError::format(extrinsics_path, format!("no row for camera {name}"))
        })?;
        let model = CameraModel::new(
            name,
            &format!("{name}_optical_frame"),
            k.width,
            k.height,
            &[k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
            Distortion::PlumbBob {
                k: k.k,
                p: [0.0, 0.0],
            },
        )?;
        cameras.push(RigCamera {
            model,
            base_link_from_camera: ego_from_base().inverse() * *ego_from_cam,
        });
    }
    Ok(Rig {
        name: RIG_NAME.into(),
        source: LICENCE.into(),
        cameras,
    })
}

/// The reference camera's stamps nearest to start + k · `period_s`, each once.
fn pick_stamps(reference: &[(i64, PathBuf)], period_s: f64) -> Vec<i64> {
    // Nearest to the ideal times, so jittered stamps do not make the frames drift.
    let period_ns = (period_s * 1e9).round() as i64;
    let (start, end) = (reference[0].0, reference[reference.len() - 1].0);
    let mut picked: Vec<i64> = Vec::new();
    let mut target = start;
    while target <= end + period_ns / 2 {
        if let Some((s, _)) = nearest(reference, target)
            && picked.last() != Some(s)
        {
            picked.push(*s);
        }
        target = target.saturating_add(period_ns.max(1));
    }
    picked
}

/// The frame at reference stamp `t`: every camera's nearest image and the poses at their
/// stamps; `None` (with a warning) when a camera is too far off or a stamp has no pose.
fn plan_frame(t: i64, lists: &[Vec<(i64, PathBuf)>], poses: &PoseTrack) -> Option<PlannedFrame> {
    let mut images = Vec::with_capacity(RING_CAMERAS.len());
    for (cam, list) in RING_CAMERAS.iter().zip(lists) {
        match nearest(list, t) {
            Some((s, p)) if (s - t).abs() <= MAX_CAMERA_GAP_NS => images.push((*s, p.clone())),
            other => {
                let gap = other.map(|(s, _)| format!("{} ms", (s - t) / 1_000_000));
                tracing::warn!(
                    frame_stamp_ns = t,
                    camera = cam,
                    gap = gap.as_deref().unwrap_or("no image"),
                    "camera more than 50 ms from ring_front_center: frame skipped"
                );
                return None;
            }
        }
    }
    let stamp_ns = images.iter().map(|i| i.0).max().unwrap_or(t);
    let mut city_from_ego = Vec::with_capacity(images.len());
    for &(s, _) in images
        .iter()
        .chain(std::iter::once(&(stamp_ns, PathBuf::new())))
    {
        match poses.at(s) {
            Some(p) => city_from_ego.push(p),
            None => {
                tracing::warn!(
                    frame_stamp_ns = t,
                    stamp_ns = s,
                    "stamp outside city_SE3_egovehicle's time range: frame skipped"
                );
                return None;
            }
        }
    }
    let city_at_stamp = city_from_ego.pop().unwrap_or(poses.first());
    Some(PlannedFrame {
        images,
        stamp_ns,
        city_from_ego,
        city_at_stamp,
    })
}

/// A drivable area's outline with its bounding box (x min, y min, x max, y max).
type DrivableArea = (Vec<[f64; 2]>, [f64; 4]);

/// The map's dividers and crossings as elements, and its drivable areas with their bounding
/// boxes, all in the map frame.
fn map_in_frame(
    vector_map: &VectorMap,
    map_from_city: &Isometry3<f64>,
) -> (Vec<MapElement>, Vec<DrivableArea>) {
    let to_map = |pts: &[[f64; 2]]| -> Vec<[f64; 2]> {
        pts.iter()
            .map(|p| {
                let q = map_from_city * Point3::new(p[0], p[1], 0.0);
                [q.x, q.y]
            })
            .collect()
    };
    let mut lines = Vec::new();
    for (class, list, closed) in [
        (ElementClass::Divider, &vector_map.dividers, false),
        (ElementClass::PedCrossing, &vector_map.crossings, true),
    ] {
        for pts in list {
            lines.push(MapElement {
                id: lines.len() as u32,
                class,
                points: to_map(pts),
                closed,
            });
        }
    }
    let drivable = vector_map
        .drivable
        .iter()
        .map(|pts| {
            let ring = to_map(pts);
            let mut bb = [
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ];
            for p in &ring {
                bb = [
                    bb[0].min(p[0]),
                    bb[1].min(p[1]),
                    bb[2].max(p[0]),
                    bb[3].max(p[1]),
                ];
            }
            (ring, bb)
        })
        .collect();
    (lines, drivable)
}

fn read_file(path: &Path) -> Result<Vec<u8>, RealError> {
    fs::read(path).map_err(|source| RealError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// The JPEG's size from its header, checked against the camera's calibration.
fn check_size(path: &Path, bytes: &[u8], model: &CameraModel) -> Result<(u32, u32), RealError> {
    let (w, h) = jpeg_size(bytes).map_err(|r| RealError::format(path, r))?;
    if (w, h) != (model.width, model.height) {
        return Err(RealError::format(
            path,
            format!(
                "image is {w}×{h}, intrinsics.feather says {}×{} for {}",
                model.width, model.height, model.name
            ),
        ));
    }
    Ok((w, h))
}

/// Builds frame `index` of the plan; `next_id` numbers its boundary loops (unique in the log).
fn make_frame(
    plan: &LogPlan,
    scene: &RealScene,
    index: usize,
    next_id: &mut u32,
) -> Result<RealFrame, RealError> {
    let f = &plan.frames[index];
    let map_from_base =
        |city_from_ego: &Isometry3<f64>| plan.map_from_city * city_from_ego * ego_from_base();
    let ref_pose = map_from_base(&f.city_at_stamp);
    let ref_inv = ref_pose.inverse();
    let mut moved = Vec::with_capacity(f.images.len());
    let mut images = Vec::with_capacity(f.images.len());
    let mut ego_poses = vec![(f.stamp_ns, ref_pose)];
    for (((stamp, path), cam), city_from_ego) in f
        .images
        .iter()
        .zip(&plan.mounted.cameras)
        .zip(&f.city_from_ego)
    {
        let jpeg = read_file(path)?;
        let (width, height) = check_size(path, &jpeg, &cam.model)?;
        let at_cam = map_from_base(city_from_ego);
        // Where the camera was when it exposed, seen from base_link at the frame's stamp.
        moved.push(RigCamera {
            model: cam.model.clone(),
            base_link_from_camera: ref_inv * at_cam * cam.base_link_from_camera,
        });
        ego_poses.push((*stamp, at_cam));
        images.push(RealImage {
            camera: cam.model.name.clone(),
            stamp_ns: *stamp,
            jpeg,
            width,
            height,
        });
    }
    ego_poses.sort_by_key(|p| p.0);
    ego_poses.dedup_by_key(|p| p.0);
    let pose = pose2_of(&ref_pose);

    // Road boundary: the outline of the union of the drivable areas near the ego.
    let mut mask = MapMask::around(pose.x, pose.y, MASK_RADIUS_M, MASK_RES_M);
    let (x0, y0) = (pose.x - MASK_RADIUS_M, pose.y - MASK_RADIUS_M);
    let (x1, y1) = (pose.x + MASK_RADIUS_M, pose.y + MASK_RADIUS_M);
    for (ring, bb) in &plan.drivable {
        if bb[2] >= x0 && bb[0] <= x1 && bb[3] >= y0 && bb[1] <= y1 {
            mask.fill_polygon(ring, &[]);
        }
    }
    let mut world = plan.lines.clone();
    let base_id = plan.lines.len() as u32;
    for ring in outline(&mask, OUTLINE_TOLERANCE_M) {
        world.push(MapElement {
            id: base_id + *next_id,
            class: ElementClass::Boundary,
            points: ring,
            closed: true,
        });
        *next_id += 1;
    }
    let (gt, elements) = frame_ground_truth(&world, &pose, &scene.grid);
    let rig = Rig {
        name: RIG_NAME.into(),
        source: LICENCE.into(),
        cameras: moved,
    };
    Ok(RealFrame {
        index,
        stamp_ns: f.stamp_ns,
        pose,
        gps: gps_of(scene.geo_origin, &pose),
        rig,
        mounted: plan.mounted.clone(),
        ego_poses,
        images,
        gt,
        drivable: Vec::new(),
        elements,
    })
}

/// Every frame of a plan, in order, handed to `sink` as it is made.
pub fn convert_plan(
    plan: &LogPlan,
    mut sink: impl FnMut(&RealScene, RealFrame) -> Result<(), RealError>,
) -> Result<usize, RealError> {
    let scene = plan.scene();
    let mut next_id = 0;
    for index in 0..plan.frames.len() {
        let frame = make_frame(plan, &scene, index, &mut next_id)?;
        sink(&scene, frame)?;
    }
    Ok(plan.frames.len())
}

/// Converts the Argoverse 2 sensor log `log` into the dataset `out` (and, with `bag`, a
/// rosbag2 bag), one frame every `period_s`; `progress(done, total)` after each frame.
/// Returns the dataset folder.
pub fn convert(
    log: &Path,
    out: &Path,
    bag: Option<&Path>,
    period_s: f64,
    mut progress: impl FnMut(usize, usize),
) -> Result<PathBuf, RealError> {
    if out.exists() {
        return Err(RealError::BadArgument(format!(
            "output folder {} already exists",
            out.display()
        )));
    }
    let plan = plan_log(log, period_s)?;
    let total = plan.len();
    tracing::info!(
        log = plan.log_id(),
        city = plan.city().code(),
        frames = total,
        "converting Argoverse 2 log"
    );
    let mut writer: Option<RealWriter> = None;
    convert_plan(&plan, |scene, frame| {
        if writer.is_none() {
            writer = Some(RealWriter::create(out, bag, scene, &frame)?);
        }
        if let Some(w) = writer.as_mut() {
            w.write(&frame)?;
        }
        progress(frame.index + 1, total);
        Ok(())
    })?;
    match writer {
        Some(w) => w.finish(),
        None => Err(RealError::Missing(format!("no frame in {}", log.display()))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utm_matches_pyproj() {
        // Reference: pyproj 3 `Proj(proj="utm", zone=17, ellps="WGS84")` at the PIT origin.
        let (e, n) = utm_forward(City::Pit.origin(), 17);
        assert!((e - 583_710.007_031_500_6).abs() < 1e-3, "{e}");
        assert!((n - 4_477_259.999_832_617).abs() < 1e-3, "{n}");
        let (e, n) = utm_forward(City::Pao.origin(), 10);
        assert!((e - 576_480.000_591_949_9).abs() < 1e-3, "{e}");
        assert!((n - 4_141_379.935_333_304).abs() < 1e-3, "{n}");
    }

    #[test]
    fn city_points_to_wgs84_like_the_devkit() {
        // pyproj inverse of origin UTM + (1000, −2000), as av2's convert_city_coords_to_wgs84.
        let p = City::Pit.to_geodetic(1000.0, -2000.0);
        let enu = EnuFrame::at(p).to_enu(LatLon {
            lat_deg: 40.423_662_245_802_554,
            lon_deg: -80.001_420_637_306_44,
        });
        assert!(enu.x.hypot(enu.y) < 0.01, "{enu:?}");
        let q = City::Atx.to_geodetic(0.0, 0.0);
        assert!((q.lat_deg - City::Atx.origin().lat_deg).abs() < 1e-9);
        assert!((q.lon_deg - City::Atx.origin().lon_deg).abs() < 1e-9);
    }

    #[test]
    fn grid_convergence_has_the_sign_of_the_offset_from_the_central_meridian() {
        // PIT is 1° east of zone 17's central meridian (81° W): grid north is rotated
        // clockwise from true north by ≈ Δλ·sin φ ≈ 0.64°, so ENU east points slightly
        // "up" in grid coordinates.
        let (_, g) = city_geodetic_and_convergence(City::Pit, 0.0, 0.0);
        let expected = (0.987_05_f64).to_radians() * 40.4418_f64.to_radians().sin();
        assert!((g - expected).abs() < 2e-4, "{g} vs {expected}");
        // PAO (122.14° W) is also east of its zone's central meridian (123° W).
        let (_, g) = city_geodetic_and_convergence(City::Pao, 0.0, 0.0);
        assert!(g > 0.0);
    }

    #[test]
    fn city_codes() {
        assert_eq!(City::from_code("WDC"), Some(City::Wdc));
        assert_eq!(City::from_code("XYZ"), None);
        for c in City::ALL {
            assert_eq!(City::from_code(c.code()), Some(c));
        }
    }

    fn track() -> PoseTrack {
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.2);
        PoseTrack {
            stamps: vec![0, 100],
            poses: vec![
                Isometry3::identity(),
                // The same end rotation written as −q must not send slerp the long way round.
                Isometry3::from_parts(
                    Translation3::new(10.0, 0.0, 0.0),
                    UnitQuaternion::new_unchecked(-rot.into_inner()),
                ),
            ],
        }
    }

    #[test]
    fn poses_interpolate_and_refuse_outside() {
        let t = track();
        let mid = t.at(25).expect("inside");
        assert!((mid.translation.x - 2.5).abs() < 1e-12);
        assert!(
            (mid.rotation.angle() - 0.05).abs() < 1e-9,
            "{}",
            mid.rotation.angle()
        );
        assert!(t.at(-1).is_none());
        assert!(t.at(101).is_none());
        assert!((t.at(100).expect("end").translation.x - 10.0).abs() < 1e-12);
    }

    #[test]
    fn nearest_image() {
        let list: Vec<(i64, PathBuf)> = [10, 20, 40].iter().map(|&s| (s, PathBuf::new())).collect();
        assert_eq!(nearest(&list, 0).map(|x| x.0), Some(10));
        assert_eq!(nearest(&list, 29).map(|x| x.0), Some(20));
        assert_eq!(nearest(&list, 31).map(|x| x.0), Some(40));
        assert_eq!(nearest(&list, 99).map(|x| x.0), Some(40));
        assert!(nearest(&[], 5).is_none());
    }

    #[test]
    fn map_dedupes_shared_boundaries_and_drops_none() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("m.json");
        let line =
            |y: f64| format!("[{{\"x\":0,\"y\":{y},\"z\":0}},{{\"x\":10,\"y\":{y},\"z\":0}}]");
        let rev = "[{\"x\":10,\"y\":0,\"z\":0},{\"x\":0,\"y\":0,\"z\":0}]";
        let json = format!(
            "{{\"lane_segments\":{{\
             \"1\":{{\"left_lane_boundary\":{},\"right_lane_boundary\":{},\
             \"left_lane_mark_type\":\"DASHED_WHITE\",\"right_lane_mark_type\":\"SOLID_WHITE\"}},\
             \"2\":{{\"left_lane_boundary\":{rev},\"right_lane_boundary\":{},\
             \"left_lane_mark_type\":\"DASHED_WHITE\",\"right_lane_mark_type\":\"NONE\"}}}},\
             \"drivable_areas\":{{}},\
             \"pedestrian_crossings\":{{\"9\":{{\"edge1\":{},\"edge2\":{}}}}}}}",
            line(0.0),
            line(-3.5),
            line(3.5),
            line(20.0),
            line(24.0)
        );
        fs::write(&path, json).expect("write");
        let map = read_map(&path).expect("map");
        // Lane 2's left is lane 1's left reversed (opposite directions): once. NONE: never.
        assert_eq!(map.dividers.len(), 2, "{:?}", map.dividers);
        assert_eq!(
            map.crossings,
            vec![vec![[0.0, 20.0], [10.0, 20.0], [10.0, 24.0], [0.0, 24.0]]]
        );
        fs::write(&path, "{\"lane_segments\":{}}").expect("write");
        let err = read_map(&path).expect_err("incomplete").to_string();
        assert!(
            err.contains("m.json") && err.contains("drivable_areas"),
            "{err}"
        );
    }
}
