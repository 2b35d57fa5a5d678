//! What the node makes of its input topics, as plain data: decoded camera images, the latest
//! `camera_info` per camera, TF, GPS → synced frames ([`Job`]s) ready for the pipeline, and the
//! state every diagnostic is built from. No DDS here: the node feeds messages in, and tests
//! (and the offline comparison of the end-to-end test) feed the same messages from a bag.

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::{Duration, Instant};

use genmapping_msgs::builtin_interfaces::Time;
use genmapping_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use genmapping_msgs::sensor_msgs::{CameraInfo, CompressedImage, Image, NavSatFix, NavSatStatus};
use genmapping_msgs::std_msgs::Header;
use genmapping_msgs::tf2_msgs::TFMessage;

use super::heading::CourseTracker;
use super::image::{Rgb, decode_compressed_at_least, decode_image};
use super::sync::{SyncedSet, Synchronizer};
use super::tf::{TfBuffer, TfError};
use crate::geometry::{CameraModel, Rig, RigCamera};
use crate::osm::{LatLon, SourceKind, TileManager};
use crate::params::NodeParams;
use crate::pipeline::{MapOutput, PriorState};

/// Arrivals kept per camera to measure its rate.
const RATE_WINDOW: usize = 20;

/// A stamp this far past the newest `/tf` sample still uses that sample for the heading, so a
/// transform that arrives just after its images is not mistaken for a missing one, ns.
const TF_LATE_TOLERANCE_NS: i64 = 500_000_000;

/// How recent a rejection must be to turn a status to WARN.
const REJECT_WARN_FOR: Duration = Duration::from_secs(10);

/// Where a camera's extrinsics come from.
#[derive(Debug, Clone, PartialEq)]
pub enum Calibration {
    /// Not usable yet, and why.
    Waiting(String),
    /// `camera_info` + TF `base_link → frame`.
    Tf,
    /// `camera_info` + the rig file's pose (TF has none for the frame).
    RigFile,
}

/// One camera as the node sees it.
#[derive(Debug, Clone)]
pub struct CameraSlot {
    /// Camera name (from `cameras`).
    pub name: String,
    /// Resolved image topic.
    pub image_topic: String,
    /// Resolved `camera_info` topic.
    pub info_topic: String,
    /// Latest valid `camera_info`.
    pub info: Option<CameraInfo>,
    /// Calibration state at the last frame.
    pub calibration: Calibration,
    /// Images accepted.
    pub images: u64,
    /// Messages rejected (images and camera_info).
    pub rejected: u64,
    /// The latest rejection: when, and `topic: reason`.
    pub last_reject: Option<(Instant, String)>,
    /// Stamp of the newest accepted image, ns.
    pub last_stamp_ns: Option<i64>,
    arrivals: VecDeque<Instant>,
}

impl CameraSlot {
    fn new(name: &str, image_topic: String, info_topic: String) -> Self {
        Self {
            name: name.to_string(),
            image_topic,
            info_topic,
            info: None,
            calibration: Calibration::Waiting("no camera_info received yet".into()),
            images: 0,
            rejected: 0,
            last_reject: None,
            last_stamp_ns: None,
            arrivals: VecDeque::new(),
        }
    }

    /// Messages per second over the recent arrivals (0 with fewer than two).
    pub fn rate_hz(&self) -> f64 {
        match (self.arrivals.front(), self.arrivals.back()) {
            (Some(a), Some(b)) if self.arrivals.len() > 1 && b > a => {
                (self.arrivals.len() - 1) as f64 / (*b - *a).as_secs_f64()
            }
            _ => 0.0,
        }
    }

    /// Seconds since the last accepted image.
    pub fn age_s(&self, now: Instant) -> Option<f64> {
        self.arrivals
            .back()
            .map(|t| now.saturating_duration_since(*t).as_secs_f64())
    }

    fn reject(&mut self, now: Instant, topic: &str, reason: String) -> String {
        self.rejected += 1;
        let text = format!("rejected {topic}: {reason}");
        self.last_reject = Some((now, text.clone()));
        text
    }
}

/// A camera image message as received.
#[derive(Debug, Clone, Copy)]
pub enum ImageMsg<'a> {
    /// `sensor_msgs/Image`.
    Raw(&'a Image),
    /// `sensor_msgs/CompressedImage`.
    Compressed(&'a CompressedImage),
}

impl ImageMsg<'_> {
    /// The message's stamp, ns.
    pub fn stamp_ns(&self) -> i64 {
        match self {
            ImageMsg::Raw(m) => m.header.stamp.as_nanos(),
            ImageMsg::Compressed(m) => m.header.stamp.as_nanos(),
        }
    }

    /// Decodes to RGB8 at full size, up to the default pixel cap; the error text names the
    /// reason.
    pub fn decode(&self) -> Result<Rgb, String> {
        self.decode_at_least(None, super::image::MAX_IMAGE_PIXELS)
    }

    /// Decodes to RGB8; a JPEG at the smallest DCT scale with at least `min_width` columns
    /// (see [`Ingest::decode_width`]). An image declaring more than `max_pixels` is refused
    /// from its header.
    pub fn decode_at_least(&self, min_width: Option<u32>, max_pixels: u64) -> Result<Rgb, String> {
        match self {
            ImageMsg::Raw(m) => decode_image(m, max_pixels),
            ImageMsg::Compressed(m) => decode_compressed_at_least(m, min_width, max_pixels),
        }
        .map_err(|e| e.to_string())
    }
}

/// A decoded image waiting in the synchronizer.
#[derive(Debug, Clone)]
pub struct Decoded {
    /// The pixels.
    pub rgb: Rgb,
    /// Time spent decoding, ms.
    pub decode_ms: f64,
}

/// One synced frame, calibrated and ready for the pipeline.
#[derive(Debug, Clone)]
pub struct Job {
    /// Stamp of the set, ns.
    pub stamp_ns: i64,
    /// The calibrated cameras of this frame.
    pub rig: Rig,
    /// One image per rig camera (`None`: missing from the set).
    pub images: Vec<Option<Rgb>>,
    /// The GPS fix, if usable.
    pub fix: Option<LatLon>,
    /// The heading, if known.
    pub yaw: Option<f64>,
    /// Where the heading came from.
    pub heading_source: HeadingSource,
    /// Configured cameras with no image or no calibration in this frame.
    pub missing: Vec<String>,
    /// Decoding time of the set's images, summed, ms.
    pub decode_ms: f64,
}

/// Where a frame's heading came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeadingSource {
    /// TF: the heading frame → base_link.
    Tf,
    /// The GPS course.
    GpsCourse,
    /// Not known.
    None,
}

/// GPS as last heard.
#[derive(Debug, Clone, Default)]
pub struct GpsState {
    /// Fix messages received.
    pub messages: u64,
    /// The latest usable fix and its stamp.
    pub fix: Option<(i64, LatLon)>,
    /// Why the latest message gave no fix, if it did not.
    pub problem: Option<String>,
    /// Wall time of the latest message.
    pub last: Option<Instant>,
}

/// TF as heard.
#[derive(Debug, Clone, Default)]
pub struct TfState {
    /// Transforms stored.
    pub transforms: u64,
    /// Transforms rejected.
    pub rejected: u64,
    /// The latest rejection.
    pub last_error: Option<String>,
}

/// What the worker reports back for the diagnostics.
#[derive(Debug, Clone, Default)]
pub struct WorkerStatus {
    /// The model's name and weights, as loaded.
    pub model: String,
    /// Frames mapped.
    pub frames: u64,
    /// Frames dropped because a newer one was ready before the worker.
    pub dropped: u64,
    /// Forward time of the latest frame, ms.
    pub forward_ms: f64,
    /// Whole pipeline time of the latest frame, ms.
    pub total_ms: f64,
    /// The latest pipeline error.
    pub last_error: Option<String>,
    /// What became of the latest frame's OSM prior (`None` before the first frame).
    pub prior: Option<PriorState>,
    /// Whether an OSM source is set up.
    pub osm_loaded: bool,
    /// Why the OSM source could not be set up, if it could not.
    pub osm_error: Option<String>,
    /// The tile sources, when the prior comes from tiles.
    pub tiles: Option<Arc<TileManager>>,
}

impl WorkerStatus {
    /// Records a frame the pipeline mapped.
    pub fn mapped(&mut self, out: &MapOutput) {
        self.frames += 1;
        self.forward_ms = out.times.forward_ms;
        self.total_ms = out.times.total_ms;
        self.prior = Some(out.prior.clone());
        self.last_error = None;
    }
}

/// The node's input state.
#[derive(Debug)]
pub struct Ingest {
    base_link: String,
    heading_frame: String,
    cameras: Vec<CameraSlot>,
    tf: TfBuffer,
    sync: Synchronizer<Decoded>,
    rig_file: Option<Rig>,
    rig_file_error: Option<String>,
    gps: GpsState,
    course: CourseTracker,
    tf_state: TfState,
    frames: u64,
    last_frame_missing: Vec<String>,
    /// Most pixels an image may declare (`limits.max_image_pixels`).
    max_image_pixels: u64,
    /// Whether a frame without a fix or heading waits for them (an OSM source is set up).
    hold_for_prior: bool,
    /// How long it waits: the sync slop.
    hold_for: Duration,
    /// The frame waiting, with its deadline.
    held: Option<(Job, Instant)>,
    /// Focal length, pixels, at which one pixel still covers at most one grid cell at the
    /// grid's farthest corner: images are not decoded finer than that.
    min_focal_px: f64,
}

/// `(secs, ns)` → ns, saturating.
fn secs_ns(s: f64) -> i64 {
    (s * 1e9).clamp(0.0, i64::MAX as f64) as i64
}

/// The yaw of a rotation (about z, from x), radians.
fn yaw_of(q: &nalgebra::UnitQuaternion<f64>) -> f64 {
    let x = q * nalgebra::Vector3::x();
    x.y.atan2(x.x)
}

impl Ingest {
    /// The state for these parameters; `topics` gives each camera's resolved
    /// (image, camera_info) topic names, in camera order.
    pub fn new(params: &NodeParams, topics: Vec<(String, String)>) -> Self {
        let (rig_file, rig_file_error) = match &params.rig_file {
            Some(path) => match Rig::load(path) {
                Ok(r) => (Some(r), None),
                Err(e) => (None, Some(e.to_string())),
            },
            None => (None, None),
        };
        let cameras = params
            .cameras
            .iter()
            .zip(topics)
            .map(|(name, (image, info))| CameraSlot::new(name, image, info))
            .collect::<Vec<_>>();
        Self {
            base_link: params.frames.base_link.clone(),
            heading_frame: params.frames.heading.clone(),
            sync: Synchronizer::new(
                cameras.len(),
                secs_ns(params.sync.slop),
                secs_ns(params.sync.camera_timeout),
            ),
            cameras,
            tf: TfBuffer::default(),
            rig_file,
            rig_file_error,
            gps: GpsState::default(),
            course: CourseTracker::new(params.heading.min_course_distance),
            tf_state: TfState::default(),
            frames: 0,
            last_frame_missing: Vec::new(),
            max_image_pixels: params.limits.max_image_pixels,
            hold_for_prior: params.osm.has_source(),
            hold_for: params.sync.slop_duration(),
            held: None,
            min_focal_px: {
                let g = &params.grid;
                let far_x = g.range_x[0].abs().max(g.range_x[1].abs());
                let far_y = g.range_y[0].abs().max(g.range_y[1].abs());
                far_x.hypot(far_y) / g.resolution
            },
        }
    }

    /// The narrowest decode of camera `cam`'s JPEGs that keeps the grid's resolution: the
    /// width at which its focal length falls to the grid's far range over its cell size
    /// (`None`, full size, before its camera_info or with an unusable one).
    pub fn decode_width(&self, cam: usize) -> Option<u32> {
        let info = self.cameras.get(cam)?.info.as_ref()?;
        let fx = if info.k[0] > 0.0 {
            info.k[0]
        } else {
            info.p[0]
        };
        let bin = f64::from(info.binning_x.max(1));
        let width = if info.roi.width > 0 {
            info.roi.width
        } else {
            info.width
        };
        let (fx, width) = (fx / bin, f64::from(width) / bin);
        if !(fx.is_finite() && fx > 0.0 && width >= 1.0 && self.min_focal_px.is_finite()) {
            return None;
        }
        let scale = (self.min_focal_px / fx).min(1.0);
        Some((width * scale).ceil().max(1.0) as u32)
    }

    /// Most pixels an image may declare before it is refused (`limits.max_image_pixels`).
    pub fn max_image_pixels(&self) -> u64 {
        self.max_image_pixels
    }

    /// Applies the parameters that can change while running (sync, heading distance).
    pub fn update_params(&mut self, params: &NodeParams) {
        self.sync = Synchronizer::new(
            self.cameras.len(),
            secs_ns(params.sync.slop),
            secs_ns(params.sync.camera_timeout),
        );
        self.course
            .set_min_distance(params.heading.min_course_distance);
        self.hold_for = params.sync.slop_duration();
    }

    /// The cameras.
    pub fn cameras(&self) -> &[CameraSlot] {
        &self.cameras
    }

    /// GPS as last heard.
    pub fn gps(&self) -> &GpsState {
        &self.gps
    }

    /// Messages dropped by the synchronizer (superseded, too old, beyond the queue).
    pub fn sync_dropped(&self) -> u64 {
        self.sync.dropped()
    }

    /// Frames made so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// An image of camera `cam`: decoded result in, the frames now ready out (in stamp order:
    /// one that waited for its heading, then the one this image completes). A rejected image
    /// returns its diagnostic text as the error.
    pub fn image(
        &mut self,
        cam: usize,
        stamp_ns: i64,
        decoded: Result<Decoded, String>,
        now: Instant,
    ) -> Result<Vec<Job>, String> {
        let Some(slot) = self.cameras.get_mut(cam) else {
            return Ok(Vec::new());
        };
        // A stamp the stream refuses is rejected like an undecodable image, by name.
        let decoded = match decoded.and_then(|d| self.sync.refuses(stamp_ns).map_or(Ok(d), Err)) {
            Ok(d) => d,
            Err(reason) => {
                let topic = slot.image_topic.clone();
                return Err(slot.reject(now, &topic, reason));
            }
        };
        slot.images += 1;
        slot.last_stamp_ns = Some(slot.last_stamp_ns.map_or(stamp_ns, |s| s.max(stamp_ns)));
        slot.arrivals.push_back(now);
        if slot.arrivals.len() > RATE_WINDOW {
            slot.arrivals.pop_front();
        }
        let mut ready: Vec<Job> = self.poll(now).into_iter().collect();
        if let Some(job) = self
            .sync
            .push(cam, stamp_ns, decoded)
            .and_then(|set| self.make_job(set))
        {
            // A newer frame ends the wait of the one before it.
            ready.extend(self.flush());
            if self.hold_for_prior && (job.yaw.is_none() || job.fix.is_none()) {
                self.held = Some((job, now + self.hold_for));
            } else {
                ready.push(job);
            }
        }
        Ok(ready)
    }

    /// The frame that waited for its heading or fix, once it has them or its wait (the sync
    /// slop, from when its set completed) is over. Callers ask after every `/tf` and fix
    /// message, and now and then besides.
    pub fn poll(&mut self, now: Instant) -> Option<Job> {
        let (stamp, needs_heading) = self
            .held
            .as_ref()
            .map(|(j, _)| (j.stamp_ns, j.yaw.is_none()))?;
        let heading = needs_heading.then(|| self.heading(stamp));
        let fix = self.gps.fix.map(|(_, f)| f);
        let (job, deadline) = self.held.as_mut()?;
        if let Some((yaw, source)) = heading {
            job.yaw = yaw;
            job.heading_source = source;
        }
        if job.fix.is_none() {
            job.fix = fix;
        }
        if (job.yaw.is_some() && job.fix.is_some()) || now >= *deadline {
            return self.held.take().map(|(j, _)| j);
        }
        None
    }

    /// Where the car is now: the newest fix with the heading at its stamp, when both are known.
    pub fn latest_pose(&self) -> Option<crate::osm::EgoPose> {
        let (stamp, fix) = self.gps.fix?;
        let (yaw, _) = self.heading(stamp);
        Some(crate::osm::EgoPose::new(fix.lat_deg, fix.lon_deg, yaw?))
    }

    /// The waiting frame, if any, as it is (at the end of a bag).
    pub fn flush(&mut self) -> Option<Job> {
        self.poll(Instant::now());
        self.held.take().map(|(j, _)| j)
    }

    /// Decodes and adds an image message (what the node and the offline replay both call).
    pub fn image_msg(
        &mut self,
        cam: usize,
        msg: ImageMsg<'_>,
        now: Instant,
    ) -> Result<Vec<Job>, String> {
        let t = Instant::now();
        let decoded = msg
            .decode_at_least(self.decode_width(cam), self.max_image_pixels)
            .map(|rgb| Decoded {
                rgb,
                decode_ms: t.elapsed().as_secs_f64() * 1e3,
            });
        self.image(cam, msg.stamp_ns(), decoded, now)
    }

    /// A `camera_info` of camera `cam`; unusable calibrations are rejected (the previous one
    /// stays) and the diagnostic text returned as the error.
    pub fn camera_info(
        &mut self,
        cam: usize,
        info: &CameraInfo,
        now: Instant,
    ) -> Result<(), String> {
        let Some(slot) = self.cameras.get_mut(cam) else {
            return Ok(());
        };
        let problem = if info.header.frame_id.trim_start_matches('/').is_empty() {
            Some("empty header.frame_id (the TF frame of the camera)".to_string())
        } else {
            CameraModel::from_camera_info(&slot.name, info, None)
                .err()
                .map(|e| e.to_string())
        };
        if let Some(reason) = problem {
            let topic = slot.info_topic.clone();
            return Err(slot.reject(now, &topic, reason));
        }
        slot.info = Some(info.clone());
        Ok(())
    }

    /// A `/tf` (or `/tf_static`) message; returns the rejections' texts.
    pub fn tf(&mut self, msg: &TFMessage, is_static: bool) -> Vec<String> {
        let mut errors = Vec::new();
        for t in &msg.transforms {
            match self.tf.insert(t, is_static) {
                Ok(()) => self.tf_state.transforms += 1,
                Err(e) => {
                    self.tf_state.rejected += 1;
                    let topic = if is_static { "/tf_static" } else { "/tf" };
                    let text = format!("rejected {topic}: {e}");
                    self.tf_state.last_error = Some(text.clone());
                    errors.push(text);
                }
            }
        }
        errors
    }

    /// A GPS fix message.
    pub fn fix(&mut self, msg: &NavSatFix, now: Instant) {
        self.gps.messages += 1;
        self.gps.last = Some(now);
        let p = LatLon::new(msg.latitude, msg.longitude);
        if msg.status.status < NavSatStatus::STATUS_FIX {
            self.gps.fix = None;
            self.gps.problem = Some(format!(
                "no fix (status {}): empty prior",
                msg.status.status
            ));
        } else if !p.is_valid() {
            self.gps.fix = None;
            self.gps.problem = Some(format!(
                "unusable fix lat {} lon {}: empty prior",
                msg.latitude, msg.longitude
            ));
        } else {
            self.gps.fix = Some((msg.header.stamp.as_nanos(), p));
            self.gps.problem = None;
            self.course.push(p);
        }
    }

    /// The pose of camera `cam`'s frame in base_link at `stamp`: TF, else the rig file.
    fn extrinsics(
        &self,
        cam: usize,
        frame_id: &str,
        stamp_ns: i64,
    ) -> Result<(nalgebra::Isometry3<f64>, Calibration), String> {
        let tf_err = match self.tf.lookup(&self.base_link, frame_id, stamp_ns) {
            Ok(iso) => return Ok((iso, Calibration::Tf)),
            Err(TfError::Extrapolation { .. }) => {
                // A moving camera mount whose newest sample is a little older than the images.
                match self.tf.lookup(&self.base_link, frame_id, 0) {
                    Ok(iso) => return Ok((iso, Calibration::Tf)),
                    Err(e) => e,
                }
            }
            Err(e) => e,
        };
        let name = &self.cameras[cam].name;
        if let Some(rig) = &self.rig_file {
            let found = rig.cameras.iter().find(|c| {
                c.model.frame_id.trim_start_matches('/') == frame_id
                    || c.model.name.eq_ignore_ascii_case(name)
            });
            if let Some(c) = found {
                return Ok((c.base_link_from_camera, Calibration::RigFile));
            }
        }
        let fallback = match (&self.rig_file, &self.rig_file_error) {
            (Some(_), _) => "the rig file has no such camera".to_string(),
            (None, Some(e)) => format!("the rig file is unusable: {e}"),
            (None, None) => "no rig file configured".to_string(),
        };
        Err(format!(
            "waiting for TF {} → {frame_id} ({tf_err}); {fallback}",
            self.base_link
        ))
    }

    /// The heading at `stamp`: TF first, then the GPS course.
    fn heading(&self, stamp_ns: i64) -> (Option<f64>, HeadingSource) {
        let at = self
            .tf
            .lookup(&self.heading_frame, &self.base_link, stamp_ns)
            .or_else(|e| match e {
                TfError::Extrapolation {
                    latest_ns,
                    stamp_ns,
                    ..
                } if stamp_ns > latest_ns && stamp_ns - latest_ns <= TF_LATE_TOLERANCE_NS => {
                    self.tf.lookup(&self.heading_frame, &self.base_link, 0)
                }
                e => Err(e),
            });
        match at {
            Ok(iso) => (Some(yaw_of(&iso.rotation)), HeadingSource::Tf),
            Err(_) => match self.course.course() {
                Some(c) => (Some(c), HeadingSource::GpsCourse),
                None => (None, HeadingSource::None),
            },
        }
    }

    /// Calibrates a synced set into a frame; `None` when no camera of it is usable.
    fn make_job(&mut self, set: SyncedSet<Decoded>) -> Option<Job> {
        let stamp = set.stamp_ns;
        let mut cameras = Vec::new();
        let mut images = Vec::new();
        let mut missing = Vec::new();
        let mut decode_ms = 0.0;
        for (i, entry) in set.messages.into_iter().enumerate() {
            let name = self.cameras[i].name.clone();
            let Some((_, decoded)) = entry else {
                missing.push(name);
                continue;
            };
            decode_ms += decoded.decode_ms;
            let Some(info) = self.cameras[i].info.clone() else {
                self.cameras[i].calibration = Calibration::Waiting(format!(
                    "no camera_info on {}",
                    self.cameras[i].info_topic
                ));
                missing.push(name);
                continue;
            };
            let frame_id = info.header.frame_id.trim_start_matches('/').to_string();
            let size = (decoded.rgb.width, decoded.rgb.height);
            let calibrated = self
                .extrinsics(i, &frame_id, stamp)
                .and_then(|(pose, how)| {
                    CameraModel::from_camera_info(&name, &info, Some(size))
                        .map(|model| {
                            (
                                RigCamera {
                                    model,
                                    base_link_from_camera: pose,
                                },
                                how,
                            )
                        })
                        .map_err(|e| e.to_string())
                });
            match calibrated {
                Ok((camera, how)) => {
                    self.cameras[i].calibration = how;
                    cameras.push(camera);
                    images.push(Some(decoded.rgb));
                }
                Err(reason) => {
                    self.cameras[i].calibration = Calibration::Waiting(reason);
                    missing.push(name);
                }
            }
        }
        self.last_frame_missing = missing.clone();
        if cameras.is_empty() {
            return None;
        }
        let (yaw, heading_source) = self.heading(stamp);
        self.frames += 1;
        Some(Job {
            stamp_ns: stamp,
            rig: Rig {
                name: "live".into(),
                source: String::new(),
                cameras,
            },
            images,
            fix: self.gps.fix.map(|(_, f)| f),
            yaw,
            heading_source,
            missing,
            decode_ms,
        })
    }

    /// The `/diagnostics` report: one status per camera, then GPS, TF, OSM and the model.
    pub fn diagnostics(
        &self,
        node: &str,
        stamp: Time,
        now: Instant,
        worker: &WorkerStatus,
    ) -> DiagnosticArray {
        let recent = |r: &Option<(Instant, String)>| {
            r.as_ref()
                .filter(|(t, _)| now.saturating_duration_since(*t) < REJECT_WARN_FOR)
                .map(|(_, s)| s.clone())
        };
        let mut status = Vec::new();
        for (i, c) in self.cameras.iter().enumerate() {
            let mut problems = Vec::new();
            if self.sync.is_missing(i) {
                problems.push(format!(
                    "missing: no image on {} within camera_timeout; maps use the other cameras",
                    c.image_topic
                ));
            } else if c.images == 0 {
                problems.push(format!("no image on {} yet", c.image_topic));
            }
            match &c.calibration {
                Calibration::Waiting(why) => problems.push(why.clone()),
                Calibration::RigFile => {
                    problems.push("extrinsics from the rig file (no TF for its frame)".into())
                }
                Calibration::Tf => {}
            }
            if let Some(r) = recent(&c.last_reject) {
                problems.push(r);
            }
            let level = if problems.is_empty() {
                DiagnosticStatus::OK
            } else {
                DiagnosticStatus::WARN
            };
            let calibration = match &c.calibration {
                Calibration::Waiting(_) => "waiting",
                Calibration::Tf => "tf",
                Calibration::RigFile => "rig_file",
            };
            status.push(DiagnosticStatus {
                level,
                name: format!("{node}: camera {}", c.name),
                message: if problems.is_empty() {
                    "ok".into()
                } else {
                    problems.join("; ")
                },
                hardware_id: c.name.clone(),
                values: vec![
                    kv("topic", c.image_topic.clone()),
                    kv("rate_hz", format!("{:.2}", c.rate_hz())),
                    kv(
                        "age_s",
                        c.age_s(now).map_or("never".into(), |a| format!("{a:.2}")),
                    ),
                    kv("calibration", calibration.into()),
                    kv("images", c.images.to_string()),
                    kv("rejected", c.rejected.to_string()),
                    kv(
                        "last_rejection",
                        c.last_reject
                            .as_ref()
                            .map_or(String::new(), |r| r.1.clone()),
                    ),
                ],
            });
        }
        let (gps_level, gps_msg) = match (&self.gps.problem, self.gps.messages) {
            (_, 0) => (
                DiagnosticStatus::WARN,
                "no GPS message yet: empty prior".to_string(),
            ),
            (Some(p), _) => (DiagnosticStatus::WARN, p.clone()),
            (None, _) => (DiagnosticStatus::OK, "fix".to_string()),
        };
        let (lat, lon) = self
            .gps
            .fix
            .map_or((String::new(), String::new()), |(_, f)| {
                (format!("{:.7}", f.lat_deg), format!("{:.7}", f.lon_deg))
            });
        status.push(DiagnosticStatus {
            level: gps_level,
            name: format!("{node}: gps"),
            message: gps_msg,
            hardware_id: String::new(),
            values: vec![
                kv("messages", self.gps.messages.to_string()),
                kv("latitude", lat),
                kv("longitude", lon),
                kv(
                    "course_rad",
                    self.course
                        .course()
                        .map_or(String::new(), |c| format!("{c:.4}")),
                ),
            ],
        });
        let waiting: Vec<&str> = self
            .cameras
            .iter()
            .filter(|c| matches!(c.calibration, Calibration::Waiting(_)) && c.info.is_some())
            .map(|c| c.name.as_str())
            .collect();
        let mut tf_problems = Vec::new();
        if !waiting.is_empty() {
            tf_problems.push(format!("waiting for extrinsics of {}", waiting.join(", ")));
        }
        if let Some(e) = &self.tf_state.last_error {
            tf_problems.push(e.clone());
        }
        status.push(DiagnosticStatus {
            level: if tf_problems.is_empty() {
                DiagnosticStatus::OK
            } else {
                DiagnosticStatus::WARN
            },
            name: format!("{node}: tf"),
            message: if tf_problems.is_empty() {
                "ok".into()
            } else {
                tf_problems.join("; ")
            },
            hardware_id: String::new(),
            values: vec![
                kv("transforms", self.tf_state.transforms.to_string()),
                kv("rejected", self.tf_state.rejected.to_string()),
            ],
        });
        status.extend(osm_statuses(node, worker, now));
        let mut model_problems = Vec::new();
        if let Some(e) = &worker.last_error {
            model_problems.push(e.clone());
        }
        if !self.last_frame_missing.is_empty() {
            model_problems.push(format!(
                "last frame without {}",
                self.last_frame_missing.join(", ")
            ));
        }
        status.push(DiagnosticStatus {
            level: if model_problems.is_empty() {
                DiagnosticStatus::OK
            } else {
                DiagnosticStatus::WARN
            },
            name: format!("{node}: model"),
            message: if model_problems.is_empty() {
                "ok".into()
            } else {
                model_problems.join("; ")
            },
            hardware_id: String::new(),
            values: vec![
                kv("model", worker.model.clone()),
                kv("frames", worker.frames.to_string()),
                kv("frames_synced", self.frames.to_string()),
                kv("frames_dropped", worker.dropped.to_string()),
                kv("sync_dropped", self.sync.dropped().to_string()),
                kv("forward_ms", format!("{:.1}", worker.forward_ms)),
                kv("total_ms", format!("{:.1}", worker.total_ms)),
            ],
        });
        DiagnosticArray {
            header: Header {
                stamp,
                frame_id: String::new(),
            },
            status,
        }
    }
}

/// One `key: value` of a diagnostic status.
fn kv(key: &str, value: String) -> KeyValue {
    KeyValue {
        key: key.to_string(),
        value,
    }
}

/// The `osm` status (the latest frame's prior: complete, partial or absent, and the tiles by
/// state), then one status per configured tile source.
fn osm_statuses(node: &str, worker: &WorkerStatus, now: Instant) -> Vec<DiagnosticStatus> {
    let (level, message) = match (&worker.osm_error, worker.osm_loaded) {
        (Some(e), _) => (DiagnosticStatus::WARN, format!("{e}: empty prior")),
        (None, false) => (
            DiagnosticStatus::WARN,
            "no OSM source configured (osm.map_file, osm.tiles_dir, osm.overpass_url): \
             empty prior"
                .to_string(),
        ),
        // Before the first frame there is nothing to say yet.
        (None, true) => match &worker.prior {
            None => (DiagnosticStatus::OK, "no frame mapped yet".to_string()),
            Some(p) if p.completeness() == "complete" => (DiagnosticStatus::OK, p.describe()),
            Some(p) => (DiagnosticStatus::WARN, p.describe()),
        },
    };
    let mut values = vec![
        kv("loaded", worker.osm_loaded.to_string()),
        kv(
            "prior",
            worker
                .prior
                .as_ref()
                .map_or("", PriorState::completeness)
                .to_string(),
        ),
    ];
    let mut out = Vec::new();
    if let Some(m) = &worker.tiles {
        let t = m.summary();
        values.extend([
            kv("tiles_present", t.present.to_string()),
            kv("tiles_pending", t.pending.to_string()),
            kv("tiles_missing", t.missing.to_string()),
            kv("tiles_failed", t.failed.to_string()),
        ]);
        for src in m.sources() {
            let recent = src
                .last_failure_at
                .is_some_and(|at| now.saturating_duration_since(at) < REJECT_WARN_FOR);
            let mut v = vec![
                kv("location", src.location.clone()),
                kv("tiles_present", src.present.to_string()),
                kv("failures", src.failures.to_string()),
                kv("last_error", src.last_error.clone().unwrap_or_default()),
            ];
            match src.kind {
                SourceKind::Cache => {
                    if let Some(c) = m.cache() {
                        let bytes = c
                            .total_bytes()
                            .map_or_else(|e| format!("unreadable: {e}"), |b| b.to_string());
                        v.push(kv("cache_bytes", bytes));
                        v.push(kv("cache_limit_bytes", c.max_bytes().to_string()));
                    }
                }
                SourceKind::Overpass => {
                    v.push(kv("tiles_pending", t.pending.to_string()));
                    v.push(kv("tiles_failed", t.failed.to_string()));
                }
                SourceKind::Extract | SourceKind::TileDir => {}
            }
            out.push(DiagnosticStatus {
                level: if recent {
                    DiagnosticStatus::WARN
                } else {
                    DiagnosticStatus::OK
                },
                name: format!("{node}: osm {}", src.kind.as_str()),
                message: match (&src.last_error, recent) {
                    (Some(e), true) => e.clone(),
                    _ => format!("{} tiles present", src.present),
                },
                hardware_id: src.location,
                values: v,
            });
        }
    }
    out.insert(
        0,
        DiagnosticStatus {
            level,
            name: format!("{node}: osm"),
            message,
            hardware_id: String::new(),
            values,
        },
    );
    out
}

#[cfg(test)]
mod tests;
