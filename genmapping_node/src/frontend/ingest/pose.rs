//! Where the car and its cameras are: the TF buffer, the GPS fixes and the course they give,
//! and the rig file that stands in for TF; the extrinsics and the heading at a stamp.

use std::time::Instant;

use genmapping_msgs::sensor_msgs::{NavSatFix, NavSatStatus};
use genmapping_msgs::tf2_msgs::TFMessage;
use nalgebra::Isometry3;

use super::calibration::Calibration;
use crate::frontend::heading::CourseTracker;
use crate::frontend::tf::{TfBuffer, TfError};
use crate::geometry::Rig;
use crate::osm::LatLon;
use crate::params::NodeParams;

/// A stamp this far past the newest `/tf` sample still uses that sample for the heading, so a
/// transform that arrives just after its images is not mistaken for a missing one, ns.
const TF_LATE_TOLERANCE_NS: i64 = 500_000_000;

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

/// TF, GPS and the rig file, as far as they have been heard.
#[derive(Debug)]
pub(super) struct Pose {
    base_link: String,
    heading_frame: String,
    tf: TfBuffer,
    pub(super) tf_state: TfState,
    pub(super) gps: GpsState,
    pub(super) course: CourseTracker,
    rig_file: Option<Rig>,
    rig_file_error: Option<String>,
}

/// The yaw of a rotation (about z, from x), radians.
fn yaw_of(q: &nalgebra::UnitQuaternion<f64>) -> f64 {
    let x = q * nalgebra::Vector3::x();
    x.y.atan2(x.x)
}

impl Pose {
    /// Nothing heard yet; the rig file of `params` loaded (or why it could not be).
    pub(super) fn new(params: &NodeParams) -> Self {
        let (rig_file, rig_file_error) = match &params.rig_file {
            Some(path) => match Rig::load(path) {
                Ok(r) => (Some(r), None),
                Err(e) => (None, Some(e.to_string())),
            },
            None => (None, None),
        };
        Self {
            base_link: params.frames.base_link.clone(),
            heading_frame: params.frames.heading.clone(),
            tf: TfBuffer::default(),
            tf_state: TfState::default(),
            gps: GpsState::default(),
            course: CourseTracker::new(params.heading.min_course_distance),
            rig_file,
            rig_file_error,
        }
    }

    /// A `/tf` (or `/tf_static`) message; returns the rejections' texts.
    pub(super) fn tf(&mut self, msg: &TFMessage, is_static: bool) -> Vec<String> {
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
    pub(super) fn fix(&mut self, msg: &NavSatFix, now: Instant) {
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

    /// The latest usable fix.
    pub(super) fn latest_fix(&self) -> Option<LatLon> {
        self.gps.fix.map(|(_, f)| f)
    }

    /// The pose in base_link of camera `name`'s optical frame `frame_id` at `stamp`: TF, else
    /// the rig file.
    pub(super) fn extrinsics(
        &self,
        name: &str,
        frame_id: &str,
        stamp_ns: i64,
    ) -> Result<(Isometry3<f64>, Calibration), String> {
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
    pub(super) fn heading(&self, stamp_ns: i64) -> (Option<f64>, HeadingSource) {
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
}
