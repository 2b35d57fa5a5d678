//! OpenLane frames in: the Waymo front camera (1920×1280 JPEG) of one segment with its OpenLane
//! 3D lane annotations (`lane3d/<segment>/<stamp>.json`), as [`RealFrame`]s of a one-camera rig
//! with partial ground truth (lane lines → divider, curbsides → boundary).
//!
//! Frames and conventions, as the OpenLane devkit and the Waymo Open Dataset define them:
//! - `lane_lines[].xyz` are in the Waymo camera frame (x forward, y left, z up, origin at the
//!   camera), and `extrinsic` takes that frame to the Waymo vehicle frame (x forward, y left,
//!   z up): OpenLane `data/Coordinate_Sys.md` and `eval/LANE_evaluation/lane3d/eval_3D_lane.py`,
//!   whose fixed permutations (`cam_representation`, `R_vg`, `R_gc`) only move between these
//!   frames and its own x-right/y-forward ground frame. The optical frame of the rig (z
//!   forward, x right, y down) is the Waymo camera frame through [`optical_in_waymo_camera`].
//! - The Waymo vehicle frame's origin is the middle of the rear axle (waymo-open-dataset#165),
//!   above the road, and the devkit's ground frame keeps that height (`Coordinate_Sys.md`).
//!   `base_link` must lie on the road (the IPM projects onto its z = 0), so every frame's
//!   `base_link` is the vehicle frame lowered to the ground height estimated from its own
//!   annotation: the median z of the visible lane points within the grid's forward range. All
//!   lane points would not do: the annotations reach 100–370 m ahead, where the road is metres
//!   above or below the car. A frame without such points takes the median of the other
//!   frames' heights.
//! - Images are the raw Waymo images, extracted from the TFRecords (OpenLane `data/README.md`),
//!   and Waymo images are not undistorted (waymo-open-dataset#53); the JSON carries no
//!   distortion coefficients, so the camera is a pinhole, as the devkit itself projects with
//!   K alone. The front lens' small radial distortion is left in.
//! - Curbside categories are 20 (left) and 21 (right) (OpenLane `anno_criterion/Lane/README.md`;
//!   a left curb at y ≈ +2.3 m carries 20 in the evaluation example); every other category is a
//!   lane line. Only points with visibility > 0.5 are used.
//! - File stems are Waymo's `timestamp_micros` × 100 (18 digits, 10 ns units: 1522688014970187
//!   µs is 2018-04-02), so `stamp_ns` = stem × 10.
//! - A JSON `pose` (4×4, vehicle → a world frame, in lane3d_1000 v1.2) is the ego pose in the
//!   scene's local `map` frame; without it every frame sits at (0, 0, 0). GPS fixes are that
//!   pose through the geodetic origin (0°, 0°): the location is not known.
//!
//! Labelled cells: those whose centre the front camera sees (in front of it and inside the
//! image), between [`NEAR_LIMIT_M`] — or the nearest annotated point, when farther: the
//! annotations start some metres beyond where the camera sees the road (12 m in the fixture,
//! the road from 9 m), and the paint between is not annotated — and the farthest annotated
//! point + [`FAR_MARGIN_M`], and no more than [`CURB_MARGIN_M`] beyond the outermost left or
//! right curbside (OpenLane annotates the lanes between the curbsides only; the fixture has a
//! parallel road with unannotated markings beyond its left curb). Every other cell is
//! [`GT_UNLABELLED`]. OpenLane does not annotate pedestrian crossings, so only divider and
//! boundary are labelled.

use std::fs;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;

use super::{
    GT_UNLABELLED, Provenance, RealError, RealFrame, RealImage, RealScene, RealWriter,
    frame_ground_truth, gps_of, jpeg_size, pose2_of,
};
use crate::classes::ElementClass;
use crate::geometry::{CameraModel, Distortion, Rig, RigCamera};
use crate::grid::BevGrid;
use crate::osm::LatLon;
use crate::sim::{MapElement, Pose2};

/// Name of the one camera of the rig.
pub const CAMERA: &str = "FRONT";
/// Optical frame of [`CAMERA`].
pub const FRAME_ID: &str = "front_optical_frame";
/// Rig name in the manifest.
pub const RIG_NAME: &str = "openlane";
/// Source dataset named in the provenance.
pub const DATASET: &str = "OpenLane (Waymo Open Dataset)";
/// Attribution and licence of OpenLane data.
pub const LICENCE: &str = "OpenLane (OpenDriveLab), Apache-2.0; Waymo Open Dataset images under \
                           the Waymo Open Dataset terms (non-commercial)";
/// Left curbside category of OpenLane.
pub const LEFT_CURBSIDE: i64 = 20;
/// Right curbside category of OpenLane.
pub const RIGHT_CURBSIDE: i64 = 21;
/// Cells farther than this beyond a curbside (outwards) are not labelled: OpenLane annotates
/// the lanes between the curbsides only, and a parallel road beyond one has its lane lines
/// unannotated.
pub const CURB_MARGIN_M: f64 = 1.0;
/// Cells nearer than this (x in `base_link`) are never labelled: under the bonnet.
pub const NEAR_LIMIT_M: f64 = 3.0;
/// Cells up to this far beyond the farthest annotated point are still labelled.
pub const FAR_MARGIN_M: f64 = 1.0;
/// A point is visible when its visibility is above this.
const VISIBLE: f64 = 0.5;
/// Fewest lane points within the grid for a frame's own ground-height estimate.
const MIN_GROUND_POINTS: usize = 5;
/// A polyline is split where consecutive visible points are farther apart than this.
const MAX_STEP_M: f64 = 5.0;
/// Tolerance on the orthonormality of rotation blocks.
const ROTATION_TOL: f64 = 1e-3;

#[derive(Debug, Deserialize)]
struct LaneFile {
    intrinsic: Vec<Vec<f64>>,
    extrinsic: Vec<Vec<f64>>,
    lane_lines: Vec<LaneLine>,
    #[serde(default)]
    pose: Option<Vec<Vec<f64>>>,
    #[serde(default)]
    file_path: Option<String>,
}

#[derive(Debug, Deserialize)]
struct LaneLine {
    category: i64,
    xyz: Vec<Vec<f64>>,
    #[serde(default)]
    visibility: Option<Vec<f64>>,
    #[serde(default)]
    track_id: Option<i64>,
}

/// One annotated line of a frame: its visible points in the Waymo vehicle frame.
#[derive(Debug, Clone)]
pub struct Lane {
    /// OpenLane category.
    pub category: i64,
    /// Divider or boundary.
    pub class: ElementClass,
    /// OpenLane `track_id` (stable within the segment), if any.
    pub track_id: Option<i64>,
    /// Visible points, vehicle frame, annotation order, split at gaps.
    pub pieces: Vec<Vec<Vector3<f64>>>,
}

/// One frame of a segment as read and checked, before the ground height is fixed.
#[derive(Debug, Clone)]
pub struct LaneFrame {
    /// The annotation file.
    pub json: PathBuf,
    /// The image file.
    pub jpeg: PathBuf,
    /// Capture stamp, nanoseconds.
    pub stamp_ns: i64,
    /// Image size from the JPEG header.
    pub size: (u32, u32),
    /// Row-major intrinsic matrix.
    pub k: [f64; 9],
    /// Waymo camera frame (x forward, y left, z up) → vehicle frame.
    pub vehicle_from_camera: Isometry3<f64>,
    /// Vehicle → world pose from the JSON, if it has one.
    pub pose: Option<Isometry3<f64>>,
    /// The annotated lines.
    pub lanes: Vec<Lane>,
}

impl LaneFrame {
    /// Median z (vehicle frame) of the visible lane points with x in [0, `x_max`], or `None`
    /// with too few of them.
    pub fn ground_height(&self, x_max: f64) -> Option<f64> {
        let mut z: Vec<f64> = self
            .lanes
            .iter()
            .flat_map(|l| l.pieces.iter().flatten())
            .filter(|p| p.x >= 0.0 && p.x <= x_max)
            .map(|p| p.z)
            .collect();
        if z.len() < MIN_GROUND_POINTS {
            return None;
        }
        Some(median(&mut z))
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The optical frame (z forward, x right, y down) in the Waymo camera frame (x forward, y
/// left, z up): the inverse of the devkit's `cam_representation`.
pub fn optical_in_waymo_camera() -> UnitQuaternion<f64> {
    // Columns: optical x (right) is −y, optical y (down) is −z, optical z (forward) is +x.
    let m = Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
    UnitQuaternion::from_matrix(&m)
}

/// A 4×4 rigid transform from nested rows, or why it is not one.
fn rigid(rows: &[Vec<f64>], what: &str) -> Result<Isometry3<f64>, String> {
    if rows.len() != 4 || rows.iter().any(|r| r.len() != 4) {
        return Err(format!(
            "{what} is not 4×4 (rows of {:?})",
            rows.iter().map(Vec::len).collect::<Vec<_>>()
        ));
    }
    if rows.iter().flatten().any(|v| !v.is_finite()) {
        return Err(format!("{what} has a non-finite entry"));
    }
    let last = &rows[3];
    if last[0].abs() > 1e-9
        || last[1].abs() > 1e-9
        || last[2].abs() > 1e-9
        || (last[3] - 1.0).abs() > 1e-9
    {
        return Err(format!(
            "{what}'s last row is {last:?}, expected [0, 0, 0, 1]"
        ));
    }
    let r = Matrix3::from_fn(|i, j| rows[i][j]);
    let err = (r.transpose() * r - Matrix3::identity()).abs().max();
    if err > ROTATION_TOL || r.determinant() < 0.0 {
        return Err(format!(
            "{what}'s rotation block is not a rotation (|RᵀR − I| = {err:.2e}, det = {:.3})",
            r.determinant()
        ));
    }
    Ok(Isometry3::from_parts(
        Translation3::new(rows[0][3], rows[1][3], rows[2][3]),
        UnitQuaternion::from_matrix(&r),
    ))
}

/// The intrinsic matrix from nested rows, or why it is not 3×3.
fn intrinsic(rows: &[Vec<f64>]) -> Result<[f64; 9], String> {
    if rows.len() != 3 || rows.iter().any(|r| r.len() != 3) {
        return Err(format!(
            "intrinsic is not 3×3 (rows of {:?})",
            rows.iter().map(Vec::len).collect::<Vec<_>>()
        ));
    }
    let mut k = [0.0; 9];
    for (i, v) in rows.iter().flatten().enumerate() {
        k[i] = *v;
    }
    Ok(k)
}

/// The lines of a frame, their visible points in the vehicle frame.
fn lanes_of(lines: &[LaneLine], vehicle_from_camera: &Isometry3<f64>) -> Result<Vec<Lane>, String> {
    let mut out = Vec::with_capacity(lines.len());
    for (i, l) in lines.iter().enumerate() {
        if l.xyz.len() != 3 {
            return Err(format!(
                "lane_lines[{i}].xyz has {} rows, expected 3 (x, y, z)",
                l.xyz.len()
            ));
        }
        let n = l.xyz[0].len();
        if l.xyz.iter().any(|r| r.len() != n) {
            return Err(format!(
                "lane_lines[{i}].xyz rows differ in length ({:?})",
                l.xyz.iter().map(Vec::len).collect::<Vec<_>>()
            ));
        }
        if l.xyz.iter().flatten().any(|v| !v.is_finite()) {
            return Err(format!("lane_lines[{i}].xyz has a non-finite coordinate"));
        }
        let visible: Vec<bool> = match &l.visibility {
            Some(v) if v.len() != n => {
                return Err(format!(
                    "lane_lines[{i}]: {} visibility values for {n} points",
                    v.len()
                ));
            }
            Some(v) => v.iter().map(|&s| s > VISIBLE).collect(),
            None => vec![true; n],
        };
        let class = if [LEFT_CURBSIDE, RIGHT_CURBSIDE].contains(&l.category) {
            ElementClass::Boundary
        } else {
            ElementClass::Divider
        };
        let mut pieces: Vec<Vec<Vector3<f64>>> = Vec::new();
        let mut cur: Vec<Vector3<f64>> = Vec::new();
        for (k, &seen) in visible.iter().enumerate() {
            if !seen {
                if cur.len() >= 2 {
                    pieces.push(std::mem::take(&mut cur));
                }
                cur.clear();
                continue;
            }
            let p = vehicle_from_camera * Point3::new(l.xyz[0][k], l.xyz[1][k], l.xyz[2][k]);
            let p = p.coords;
            // A jump between visible points is a gap in the annotation, not a line across it.
            if let Some(last) = cur.last()
                && (p.xy() - last.xy()).norm() > MAX_STEP_M
            {
                if cur.len() >= 2 {
                    pieces.push(std::mem::take(&mut cur));
                }
                cur.clear();
            }
            cur.push(p);
        }
        if cur.len() >= 2 {
            pieces.push(cur);
        }
        out.push(Lane {
            category: l.category,
            class,
            track_id: l.track_id,
            pieces,
        });
    }
    Ok(out)
}

fn read(path: &Path) -> Result<Vec<u8>, RealError> {
    fs::read(path).map_err(|source| RealError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Capture stamp of an OpenLane file stem (Waymo `timestamp_micros` × 100), nanoseconds.
pub fn stamp_ns_of_stem(stem: &str) -> Option<i64> {
    if stem.is_empty() || !stem.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    stem.parse::<i64>().ok()?.checked_mul(10)
}

/// Reads and checks one annotation file and its image.
pub fn read_frame(json: &Path, jpeg: &Path) -> Result<LaneFrame, RealError> {
    let stem = json
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or_default();
    let stamp_ns = stamp_ns_of_stem(stem).ok_or_else(|| {
        RealError::format(
            json,
            format!("file name {stem:?} is not an OpenLane stamp (digits, Waymo µs × 100)"),
        )
    })?;
    let text = fs::read_to_string(json).map_err(|source| RealError::Io {
        path: json.to_path_buf(),
        source,
    })?;
    let file: LaneFile = serde_json::from_str(&text)
        .map_err(|e| RealError::format(json, format!("not an OpenLane lane3d JSON: {e}")))?;
    if let Some(fp) = &file.file_path {
        let named = Path::new(fp).file_stem().and_then(|s| s.to_str());
        if named != Some(stem) {
            return Err(RealError::format(
                json,
                format!("file_path {fp:?} names another frame than {stem}"),
            ));
        }
    }
    let k = intrinsic(&file.intrinsic).map_err(|r| RealError::format(json, r))?;
    let vehicle_from_camera =
        rigid(&file.extrinsic, "extrinsic").map_err(|r| RealError::format(json, r))?;
    let pose = match &file.pose {
        Some(p) => Some(rigid(p, "pose").map_err(|r| RealError::format(json, r))?),
        None => None,
    };
    let lanes =
        lanes_of(&file.lane_lines, &vehicle_from_camera).map_err(|r| RealError::format(json, r))?;
    if !jpeg.is_file() {
        return Err(RealError::Missing(format!(
            "no image {} for the annotation {}",
            jpeg.display(),
            json.display()
        )));
    }
    let bytes = read(jpeg)?;
    let size = jpeg_size(&bytes).map_err(|r| RealError::format(jpeg, r))?;
    // The principal point must lie on the image: a K for another image size would pass
    // every other check and misplace the whole ground truth.
    if !(k[2] > 0.0 && k[2] < f64::from(size.0) && k[5] > 0.0 && k[5] < f64::from(size.1)) {
        return Err(RealError::format(
            json,
            format!(
                "principal point ({}, {}) is outside the {}×{} image {}",
                k[2],
                k[5],
                size.0,
                size.1,
                jpeg.display()
            ),
        ));
    }
    // Validate K now, so that a bad one fails before anything is written.
    CameraModel::new(CAMERA, FRAME_ID, size.0, size.1, &k, Distortion::None)?;
    Ok(LaneFrame {
        json: json.to_path_buf(),
        jpeg: jpeg.to_path_buf(),
        stamp_ns,
        size,
        k,
        vehicle_from_camera,
        pose,
        lanes,
    })
}

/// The segment folder under `dir`: `dir` itself when it holds files of `ext`, else its one
/// sub-folder (named `segment-…`), else the sub-folder named `segment`.
fn segment_dir(dir: &Path, ext: &str, segment: Option<&str>) -> Result<PathBuf, RealError> {
    let io = |source| RealError::Io {
        path: dir.to_path_buf(),
        source,
    };
    if !dir.is_dir() {
        return Err(RealError::Missing(format!(
            "{} is not a folder",
            dir.display()
        )));
    }
    if let Some(s) = segment {
        let sub = dir.join(s);
        if sub.is_dir() {
            return Ok(sub);
        }
    }
    let mut subs = Vec::new();
    for e in fs::read_dir(dir).map_err(io)? {
        let p = e.map_err(io)?.path();
        if p.is_file() && p.extension().is_some_and(|x| x == ext) {
            return Ok(dir.to_path_buf());
        }
        if p.is_dir() {
            subs.push(p);
        }
    }
    subs.sort();
    match subs.as_slice() {
        [one] => Ok(one.clone()),
        [] => Err(RealError::Missing(format!(
            "no .{ext} file and no segment folder in {}",
            dir.display()
        ))),
        many => Err(RealError::BadArgument(format!(
            "{} holds {} segment folders ({}, …): give one segment's folder",
            dir.display(),
            many.len(),
            many[0].file_name().unwrap_or_default().to_string_lossy()
        ))),
    }
}

/// One segment ready to convert: every frame read and checked.
#[derive(Debug, Clone)]
pub struct SegmentPlan {
    /// Segment name (the lane3d folder's name).
    pub segment: String,
    /// Frames in stamp order.
    pub frames: Vec<LaneFrame>,
}

/// Reads the segment: `lane3d` is a segment folder of `<stamp>.json` (or a folder holding
/// one), `images` the matching folder of `<stamp>.jpg` (or a folder holding it by name).
pub fn plan_segment(images: &Path, lane3d: &Path) -> Result<SegmentPlan, RealError> {
    let lane_dir = segment_dir(lane3d, "json", None)?;
    let segment = lane_dir
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "openlane".into());
    let image_dir = segment_dir(images, "jpg", Some(&segment))?;
    let io = |source| RealError::Io {
        path: lane_dir.clone(),
        source,
    };
    let mut jsons = Vec::new();
    for e in fs::read_dir(&lane_dir).map_err(io)? {
        let p = e.map_err(io)?.path();
        if p.is_file() && p.extension().is_some_and(|x| x == "json") {
            jsons.push(p);
        }
    }
    if jsons.is_empty() {
        return Err(RealError::Missing(format!(
            "no lane3d .json file in {}",
            lane_dir.display()
        )));
    }
    let mut frames = Vec::with_capacity(jsons.len());
    for json in &jsons {
        let stem = json.file_stem().unwrap_or_default();
        let mut jpeg = image_dir.join(stem);
        jpeg.set_extension("jpg");
        frames.push(read_frame(json, &jpeg)?);
    }
    frames.sort_by_key(|f| f.stamp_ns);
    let with_pose = frames.iter().filter(|f| f.pose.is_some()).count();
    if with_pose != 0 && with_pose != frames.len() {
        return Err(RealError::format(
            &lane_dir,
            format!(
                "{with_pose} of {} frames carry a pose: a trajectory needs all or none",
                frames.len()
            ),
        ));
    }
    Ok(SegmentPlan { segment, frames })
}

/// The classes OpenLane labels.
pub fn labelled_classes() -> Vec<ElementClass> {
    vec![ElementClass::Divider, ElementClass::Boundary]
}

impl SegmentPlan {
    /// The scene of this segment on `grid`.
    pub fn scene(&self, grid: &BevGrid) -> RealScene {
        RealScene {
            provenance: Provenance {
                dataset: DATASET.into(),
                scene: self.segment.clone(),
                licence: LICENCE.into(),
            },
            rig_name: RIG_NAME.into(),
            geo_origin: LatLon::new(0.0, 0.0),
            labelled: labelled_classes(),
            grid: *grid,
        }
    }

    /// Ground height of every frame in its vehicle frame: its own estimate, else the median
    /// of the others'.
    pub fn ground_heights(&self, grid: &BevGrid) -> Result<Vec<f64>, RealError> {
        let own: Vec<Option<f64>> = self
            .frames
            .iter()
            .map(|f| f.ground_height(grid.x_max()))
            .collect();
        let mut known: Vec<f64> = own.iter().flatten().copied().collect();
        if known.is_empty() {
            return Err(RealError::Missing(format!(
                "segment {}: no frame has {MIN_GROUND_POINTS} visible lane points within \
                 {} m to place the ground",
                self.segment,
                grid.x_max()
            )));
        }
        let fallback = median(&mut known);
        Ok(own
            .into_iter()
            .zip(&self.frames)
            .map(|(h, f)| {
                h.unwrap_or_else(|| {
                    tracing::warn!(
                        file = %f.json.display(),
                        ground_m = fallback,
                        "too few lane points near the car: the segment's ground height is used"
                    );
                    fallback
                })
            })
            .collect())
    }
}

/// y at `x` of a line through `points` (x, y), linear between them and constant beyond its
/// ends; `None` without points.
pub fn y_at(points: &[[f64; 2]], x: f64) -> Option<f64> {
    let mut p = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]));
    let (first, last) = (*p.first()?, *p.last()?);
    if x <= first[0] {
        return Some(first[1]);
    }
    if x >= last[0] {
        return Some(last[1]);
    }
    let i = p.partition_point(|q| q[0] <= x).clamp(1, p.len() - 1);
    let (a, b) = (p[i - 1], p[i]);
    let t = if b[0] > a[0] {
        (x - a[0]) / (b[0] - a[0])
    } else {
        0.0
    };
    Some(a[1] + t * (b[1] - a[1]))
}

/// The outermost curbside of `category` at `x`: largest y for the left one, smallest for the
/// right one; `None` when the frame has none.
fn curb_at(lanes: &[Lane], category: i64, x: f64) -> Option<f64> {
    let ys = lanes
        .iter()
        .filter(|l| l.category == category)
        .filter_map(|l| {
            let pts: Vec<[f64; 2]> = l.pieces.iter().flatten().map(|p| [p.x, p.y]).collect();
            y_at(&pts, x)
        });
    if category == LEFT_CURBSIDE {
        ys.reduce(f64::max)
    } else {
        ys.reduce(f64::min)
    }
}

/// Builds frame `index` of the plan with `base_link` at `ground` (vehicle-frame z).
pub fn make_frame(
    plan: &SegmentPlan,
    index: usize,
    ground: f64,
    grid: &BevGrid,
) -> Result<RealFrame, RealError> {
    let f = plan
        .frames
        .get(index)
        .ok_or_else(|| RealError::Missing(format!("no frame {index} in {}", plan.segment)))?;
    let jpeg = read(&f.jpeg)?;
    let (width, height) = jpeg_size(&jpeg).map_err(|r| RealError::format(&f.jpeg, r))?;
    if (width, height) != f.size {
        return Err(RealError::format(
            &f.jpeg,
            format!(
                "changed while converting: {width}×{height}, was {:?}",
                f.size
            ),
        ));
    }
    let base_from_vehicle = Isometry3::translation(0.0, 0.0, -ground);
    let base_from_camera = base_from_vehicle
        * f.vehicle_from_camera
        * Isometry3::from_parts(Translation3::identity(), optical_in_waymo_camera());
    let model = CameraModel::new(CAMERA, FRAME_ID, width, height, &f.k, Distortion::None)?;
    let rig = Rig {
        name: RIG_NAME.into(),
        source: format!("{DATASET} {}, {LICENCE}", plan.segment),
        cameras: vec![RigCamera {
            model: model.clone(),
            base_link_from_camera: base_from_camera,
        }],
    };
    let map_from_base = match &f.pose {
        Some(p) => p * base_from_vehicle.inverse(),
        None => Isometry3::identity(),
    };
    let pose = match f.pose {
        Some(_) => pose2_of(&map_from_base),
        None => Pose2 {
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
        },
    };
    // Lines in base_link; the rasterizer takes map-frame elements and a pose, so the pose is
    // the identity here.
    let (lines, near, far) = base_link_lines(&f.lanes);
    let identity = Pose2 {
        x: 0.0,
        y: 0.0,
        yaw: 0.0,
    };
    let (mut gt, elements) = frame_ground_truth(&lines, &identity, grid);
    let near = near.max(NEAR_LIMIT_M);
    let far = far + FAR_MARGIN_M;
    let camera_from_base = base_from_camera.inverse();
    mark_unseen(
        &mut gt,
        grid,
        &f.lanes,
        (near, far),
        &model,
        &camera_from_base,
    );
    Ok(RealFrame {
        index,
        stamp_ns: f.stamp_ns,
        pose,
        gps: gps_of(LatLon::new(0.0, 0.0), &pose),
        rig: rig.clone(),
        mounted: rig,
        ego_poses: vec![(f.stamp_ns, map_from_base)],
        images: vec![RealImage {
            camera: CAMERA.into(),
            stamp_ns: f.stamp_ns,
            jpeg,
            width,
            height,
        }],
        gt,
        drivable: Vec::new(),
        elements,
    })
}

/// The lanes' pieces as map elements in base_link, with the nearest and farthest x of
/// their points.
fn base_link_lines(lanes: &[Lane]) -> (Vec<MapElement>, f64, f64) {
    let mut lines = Vec::new();
    let (mut near, mut far) = (f64::INFINITY, f64::NEG_INFINITY);
    for (i, lane) in lanes.iter().enumerate() {
        let id = lane
            .track_id
            .and_then(|t| u32::try_from(t).ok())
            .unwrap_or(1_000_000 + i as u32);
        for piece in &lane.pieces {
            for p in piece {
                near = near.min(p.x);
                far = far.max(p.x);
            }
            lines.push(MapElement {
                id,
                class: lane.class,
                points: piece.iter().map(|p| [p.x, p.y]).collect(),
                closed: false,
            });
        }
    }
    (lines, near, far)
}

/// Marks unlabelled the cells of `gt` the camera does not see or the annotation does not
/// cover: outside `near..=far`, beyond the curbsides, or outside the image.
fn mark_unseen(
    gt: &mut [u8],
    grid: &BevGrid,
    lanes: &[Lane],
    (near, far): (f64, f64),
    model: &CameraModel,
    camera_from_base: &Isometry3<f64>,
) {
    for col in 0..grid.cols {
        let (x, _) = grid.cell_center(0, col);
        let left = curb_at(lanes, LEFT_CURBSIDE, x).map_or(f64::INFINITY, |y| y + CURB_MARGIN_M);
        let right =
            curb_at(lanes, RIGHT_CURBSIDE, x).map_or(f64::NEG_INFINITY, |y| y - CURB_MARGIN_M);
        for row in 0..grid.rows {
            let (x, y) = grid.cell_center(row, col);
            let seen = x >= near
                && x <= far
                && y <= left
                && y >= right
                && model
                    .project(&(camera_from_base * Point3::new(x, y, 0.0)).coords)
                    .is_some_and(|(u, v)| model.in_image(u, v));
            if !seen {
                gt[row * grid.cols + col] = GT_UNLABELLED;
            }
        }
    }
}

/// Converts the OpenLane segment of `lane3d` (annotations) and `images` into the dataset
/// `out` and, with `bag`, a rosbag2 bag; every input is checked before anything is written.
/// Returns the dataset folder.
pub fn convert(
    images: &Path,
    lane3d: &Path,
    out: &Path,
    bag: Option<&Path>,
) -> Result<PathBuf, RealError> {
    if out.exists() {
        return Err(RealError::BadArgument(format!(
            "output folder {} already exists",
            out.display()
        )));
    }
    let plan = plan_segment(images, lane3d)?;
    let grid = BevGrid::default();
    let grounds = plan.ground_heights(&grid)?;
    tracing::info!(
        segment = %plan.segment,
        frames = plan.frames.len(),
        "converting OpenLane segment"
    );
    let scene = plan.scene(&grid);
    let mut writer: Option<RealWriter> = None;
    for (index, ground) in grounds.iter().enumerate() {
        let frame = make_frame(&plan, index, *ground, &grid)?;
        tracing::debug!(index, ground_m = ground, "frame");
        if writer.is_none() {
            writer = Some(RealWriter::create(out, bag, &scene, &frame)?);
        }
        if let Some(w) = writer.as_mut() {
            w.write(&frame)?;
        }
    }
    match writer {
        Some(w) => w.finish(),
        None => Err(RealError::Missing(format!(
            "no frame in {}",
            lane3d.display()
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stems_are_waymo_microseconds_times_100() {
        // 1522688014970187 µs = 2018-04-02T17:33:34.970187Z.
        assert_eq!(
            stamp_ns_of_stem("152268801497018700"),
            Some(1_522_688_014_970_187_000)
        );
        assert_eq!(stamp_ns_of_stem("12a"), None);
        assert_eq!(stamp_ns_of_stem(""), None);
        assert_eq!(stamp_ns_of_stem("-5"), None);
        assert_eq!(stamp_ns_of_stem("99999999999999999999"), None);
    }

    #[test]
    fn the_optical_axes_map_onto_forward_right_down_of_the_waymo_camera() {
        let q = optical_in_waymo_camera();
        let near = |a: Vector3<f64>, b: Vector3<f64>| (a - b).norm() < 1e-12;
        assert!(near(q * Vector3::z(), Vector3::x()), "z forward");
        assert!(near(q * Vector3::x(), -Vector3::y()), "x right");
        assert!(near(q * Vector3::y(), -Vector3::z()), "y down");
    }

    fn row4(r: [f64; 4]) -> Vec<f64> {
        r.to_vec()
    }

    #[test]
    fn rigid_transforms_are_checked() {
        let id = vec![
            row4([1.0, 0.0, 0.0, 1.5]),
            row4([0.0, 1.0, 0.0, 0.0]),
            row4([0.0, 0.0, 1.0, 2.0]),
            row4([0.0, 0.0, 0.0, 1.0]),
        ];
        let iso = rigid(&id, "extrinsic").expect("identity rotation");
        assert!((iso.translation.vector - Vector3::new(1.5, 0.0, 2.0)).norm() < 1e-12);
        let mut scaled = id.clone();
        scaled[0][0] = 2.0;
        assert!(
            rigid(&scaled, "extrinsic")
                .unwrap_err()
                .contains("not a rotation")
        );
        let mut mirrored = id.clone();
        mirrored[1][1] = -1.0;
        assert!(
            rigid(&mirrored, "extrinsic")
                .unwrap_err()
                .contains("not a rotation")
        );
        assert!(rigid(&id[..3], "extrinsic").unwrap_err().contains("4×4"));
        let mut bottom = id.clone();
        bottom[3][0] = 0.5;
        assert!(
            rigid(&bottom, "extrinsic")
                .unwrap_err()
                .contains("last row")
        );
        let mut nan = id;
        nan[2][3] = f64::NAN;
        assert!(rigid(&nan, "extrinsic").unwrap_err().contains("non-finite"));
    }

    fn line(category: i64, xyz: [Vec<f64>; 3], vis: Option<Vec<f64>>) -> LaneLine {
        LaneLine {
            category,
            xyz: xyz.to_vec(),
            visibility: vis,
            track_id: Some(7),
        }
    }

    #[test]
    fn only_visible_points_are_kept_and_gaps_split_the_line() {
        // Camera 2 m above the vehicle origin, level: points 2.3 m below it are 0.3 m below
        // the origin.
        let cam = Isometry3::translation(1.5, 0.0, 2.0);
        let xs = vec![10.0, 11.0, 12.0, 13.0, 30.0, 31.0];
        let n = xs.len();
        let l = line(
            21,
            [xs, vec![-2.0; n], vec![-2.3; n]],
            Some(vec![1.0, 1.0, 0.0, 1.0, 1.0, 1.0]),
        );
        let lanes = lanes_of(&[l], &cam).expect("valid");
        assert_eq!(lanes[0].class, ElementClass::Boundary);
        let lens: Vec<usize> = lanes[0].pieces.iter().map(Vec::len).collect();
        // [10, 11] | invisible 12 | [13] alone is dropped, 30 is a jump | [30, 31].
        assert_eq!(lens, vec![2, 2], "{:?}", lanes[0].pieces);
        let p = lanes[0].pieces[0][0];
        assert!((p - Vector3::new(11.5, -2.0, -0.3)).norm() < 1e-12, "{p:?}");
        let divider = lanes_of(
            &[line(
                1,
                [vec![10.0, 11.0], vec![0.0; 2], vec![-2.3; 2]],
                None,
            )],
            &cam,
        )
        .expect("valid");
        assert_eq!(divider[0].class, ElementClass::Divider);
        assert_eq!(divider[0].pieces[0].len(), 2, "no visibility: all visible");
    }

    #[test]
    fn malformed_lines_are_refused() {
        let cam = Isometry3::identity();
        let two_rows = LaneLine {
            category: 1,
            xyz: vec![vec![1.0], vec![2.0]],
            visibility: None,
            track_id: None,
        };
        assert!(
            lanes_of(&[two_rows], &cam)
                .unwrap_err()
                .contains("expected 3")
        );
        let ragged = line(1, [vec![1.0, 2.0], vec![0.0], vec![0.0, 0.0]], None);
        assert!(lanes_of(&[ragged], &cam).unwrap_err().contains("differ"));
        let vis = line(
            1,
            [vec![1.0, 2.0], vec![0.0; 2], vec![0.0; 2]],
            Some(vec![1.0]),
        );
        assert!(lanes_of(&[vis], &cam).unwrap_err().contains("visibility"));
    }

    #[test]
    fn curbs_are_interpolated_and_held_beyond_their_ends() {
        let pts = [[20.0, 3.0], [10.0, 2.0]];
        assert_eq!(y_at(&pts, 15.0), Some(2.5));
        assert_eq!(y_at(&pts, 0.0), Some(2.0));
        assert_eq!(y_at(&pts, 40.0), Some(3.0));
        assert_eq!(y_at(&[], 1.0), None);
        let curb = |category, y: f64| Lane {
            category,
            class: ElementClass::Boundary,
            track_id: None,
            pieces: vec![vec![Vector3::new(10.0, y, 0.0), Vector3::new(20.0, y, 0.0)]],
        };
        let lanes = [
            curb(LEFT_CURBSIDE, 2.0),
            curb(LEFT_CURBSIDE, 5.0),
            curb(RIGHT_CURBSIDE, -9.0),
        ];
        assert_eq!(
            curb_at(&lanes, LEFT_CURBSIDE, 15.0),
            Some(5.0),
            "the outermost left curb"
        );
        assert_eq!(curb_at(&lanes, RIGHT_CURBSIDE, 15.0), Some(-9.0));
        assert_eq!(curb_at(&lanes[..2], RIGHT_CURBSIDE, 15.0), None);
    }

    #[test]
    fn the_ground_is_the_median_height_of_nearby_points() {
        let pts = |z: f64, x0: f64| {
            (0..4)
                .map(|i| Vector3::new(x0 + f64::from(i), 0.0, z))
                .collect()
        };
        let frame = LaneFrame {
            json: PathBuf::new(),
            jpeg: PathBuf::new(),
            stamp_ns: 0,
            size: (10, 10),
            k: [0.0; 9],
            vehicle_from_camera: Isometry3::identity(),
            pose: None,
            lanes: vec![Lane {
                category: 1,
                class: ElementClass::Divider,
                track_id: None,
                // Near points at −0.3 and −0.35; far ones (uphill, beyond the grid) ignored.
                pieces: vec![pts(-0.3, 10.0), pts(-0.35, 20.0), pts(5.0, 100.0)],
            }],
        };
        let g = frame.ground_height(30.0).expect("8 points");
        assert!((g + 0.325).abs() < 1e-12, "{g}");
        assert_eq!(frame.ground_height(5.0), None, "no point within 5 m");
    }
}
