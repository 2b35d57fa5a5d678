//! What the node makes of its input topics, as plain data: decoded camera images, the latest
//! `camera_info` per camera, TF, GPS → synced frames ([`Job`]s) ready for the pipeline, and the
//! state every diagnostic is built from. No DDS here: the node feeds messages in, and tests
//! (and the offline comparison of the end-to-end test) feed the same messages from a bag.

mod calibration;
mod diagnostics;
mod pose;

use std::time::{Duration, Instant};

use genmapping_msgs::sensor_msgs::{CameraInfo, CompressedImage, Image, NavSatFix};
use genmapping_msgs::tf2_msgs::TFMessage;

pub use self::calibration::{Calibration, CameraSlot};
pub use self::diagnostics::WorkerStatus;
use self::pose::Pose;
pub use self::pose::{GpsState, HeadingSource, TfState};
use super::image::{Rgb, decode_compressed_at_least, decode_image};
use super::sync::{SyncedSet, Synchronizer};
use crate::geometry::{Rig, RigCamera};
use crate::osm::LatLon;
use crate::params::NodeParams;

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
        self.decode_at_least(None, crate::frontend::image::MAX_IMAGE_PIXELS)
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

/// The node's input state.
#[derive(Debug)]
pub struct Ingest {
    cameras: Vec<CameraSlot>,
    sync: Synchronizer<Decoded>,
    pose: Pose,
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
    /// The grid's farthest corner from the ego, in cells.
    far_cells: f64,
    /// Focal length, pixels, at which a grid cell at the grid's farthest corner still spans
    /// `ipm.decode_pixels_per_cell` pixels: images are not decoded finer than that.
    min_focal_px: f64,
}

/// `(secs, ns)` → ns, saturating.
fn secs_ns(s: f64) -> i64 {
    (s * 1e9).clamp(0.0, i64::MAX as f64) as i64
}

impl Ingest {
    /// The state for these parameters; `topics` gives each camera's resolved
    /// (image, camera_info) topic names, in camera order.
    pub fn new(params: &NodeParams, topics: Vec<(String, String)>) -> Self {
        let cameras = params
            .cameras
            .iter()
            .zip(topics)
            .map(|(name, (image, info))| CameraSlot::new(name, image, info))
            .collect::<Vec<_>>();
        let g = &params.grid;
        let far_cells = crate::grid::far_corner_m(g.range_x, g.range_y) / g.resolution;
        Self {
            sync: Synchronizer::new(
                cameras.len(),
                secs_ns(params.sync.slop),
                secs_ns(params.sync.camera_timeout),
            ),
            cameras,
            pose: Pose::new(params),
            frames: 0,
            last_frame_missing: Vec::new(),
            max_image_pixels: params.limits.max_image_pixels,
            hold_for_prior: params.osm.has_source(),
            hold_for: params.sync.slop_duration(),
            held: None,
            far_cells,
            min_focal_px: far_cells * params.ipm.decode_pixels_per_cell,
        }
    }

    /// The narrowest decode of camera `cam`'s JPEGs that keeps the grid's resolution: the
    /// width at which its focal length falls to the grid's far range over its cell size, times
    /// `ipm.decode_pixels_per_cell` (`None`, full size, before its camera_info or with an
    /// unusable one).
    pub fn decode_width(&self, cam: usize) -> Option<u32> {
        self.cameras.get(cam)?.decode_width(self.min_focal_px)
    }

    /// Most pixels an image may declare before it is refused (`limits.max_image_pixels`).
    pub fn max_image_pixels(&self) -> u64 {
        self.max_image_pixels
    }

    /// Applies the parameters that can change while running (sync, heading distance, decode).
    pub fn update_params(&mut self, params: &NodeParams) {
        // The grid itself changes only on a restart: the far corner stays the one mapped.
        self.min_focal_px = self.far_cells * params.ipm.decode_pixels_per_cell;
        self.sync = Synchronizer::new(
            self.cameras.len(),
            secs_ns(params.sync.slop),
            secs_ns(params.sync.camera_timeout),
        );
        self.pose
            .course
            .set_min_distance(params.heading.min_course_distance);
        self.hold_for = params.sync.slop_duration();
    }

    /// The cameras.
    pub fn cameras(&self) -> &[CameraSlot] {
        &self.cameras
    }

    /// GPS as last heard.
    pub fn gps(&self) -> &GpsState {
        &self.pose.gps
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
        slot.accepted(stamp_ns, now);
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
        let heading = needs_heading.then(|| self.pose.heading(stamp));
        let fix = self.pose.latest_fix();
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
        let (stamp, fix) = self.pose.gps.fix?;
        let (yaw, _) = self.pose.heading(stamp);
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
        match self.cameras.get_mut(cam) {
            Some(slot) => slot.set_info(info, now),
            None => Ok(()),
        }
    }

    /// A `/tf` (or `/tf_static`) message; returns the rejections' texts.
    pub fn tf(&mut self, msg: &TFMessage, is_static: bool) -> Vec<String> {
        self.pose.tf(msg, is_static)
    }

    /// A GPS fix message.
    pub fn fix(&mut self, msg: &NavSatFix, now: Instant) {
        self.pose.fix(msg, now);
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
            let Some(frame_id) = self.cameras[i].frame_id() else {
                self.cameras[i].calibration = Calibration::Waiting(format!(
                    "no camera_info on {}",
                    self.cameras[i].info_topic
                ));
                missing.push(name);
                continue;
            };
            let size = (decoded.rgb.width, decoded.rgb.height);
            let calibrated =
                self.pose
                    .extrinsics(&name, &frame_id, stamp)
                    .and_then(|(pose, how)| {
                        let model = self.cameras[i].model_for(size)?;
                        Ok((
                            RigCamera {
                                model,
                                base_link_from_camera: pose,
                            },
                            how,
                        ))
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
        let (yaw, heading_source) = self.pose.heading(stamp);
        self.frames += 1;
        Some(Job {
            stamp_ns: stamp,
            rig: Rig {
                name: "live".into(),
                source: String::new(),
                cameras,
            },
            images,
            fix: self.pose.latest_fix(),
            yaw,
            heading_source,
            missing,
            decode_ms,
        })
    }
}

#[cfg(test)]
mod tests;
