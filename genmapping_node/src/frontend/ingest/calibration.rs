//! One camera as the node sees it: its topics and arrival figures, and its calibration, the
//! latest usable `camera_info` turned into a camera model once and kept until a different
//! message arrives (a driver republishes the same calibration with every image).

use std::collections::VecDeque;
use std::time::Instant;

use genmapping_msgs::sensor_msgs::CameraInfo;

use crate::geometry::CameraModel;

/// Arrivals kept per camera to measure its rate.
const RATE_WINDOW: usize = 20;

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

/// A camera's intrinsics from one `camera_info`: the message, the camera model at the size it
/// describes, and the model at the size images last came in (decoders may scale them down).
#[derive(Debug, Clone)]
struct Intrinsics {
    info: CameraInfo,
    model: CameraModel,
    sized: Option<CameraModel>,
}

impl Intrinsics {
    /// Validates `info` for camera `name`; the error says why it is unusable.
    fn new(name: &str, info: &CameraInfo) -> Result<Self, String> {
        if info.header.frame_id.trim_start_matches('/').is_empty() {
            return Err("empty header.frame_id (the TF frame of the camera)".to_string());
        }
        let model = CameraModel::from_camera_info(name, info, None).map_err(|e| e.to_string())?;
        Ok(Self {
            info: info.clone(),
            model,
            sized: None,
        })
    }

    /// Whether `info` calibrates the camera as this one does (its stamp aside).
    fn same_as(&self, info: &CameraInfo) -> bool {
        let mut mine = self.info.clone();
        mine.header.stamp = info.header.stamp;
        mine == *info
    }

    /// The camera model for images of `size`, converted once per size.
    fn model_for(&mut self, name: &str, size: (u32, u32)) -> Result<CameraModel, String> {
        if size == (self.model.width, self.model.height) {
            return Ok(self.model.clone());
        }
        if let Some(m) = self.sized.as_ref().filter(|m| (m.width, m.height) == size) {
            return Ok(m.clone());
        }
        let m = CameraModel::from_camera_info(name, &self.info, Some(size))
            .map_err(|e| e.to_string())?;
        self.sized = Some(m.clone());
        Ok(m)
    }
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
    intrinsics: Option<Intrinsics>,
    arrivals: VecDeque<Instant>,
}

impl CameraSlot {
    /// A camera that has sent nothing yet.
    pub(super) fn new(name: &str, image_topic: String, info_topic: String) -> Self {
        Self {
            name: name.to_string(),
            image_topic,
            info_topic,
            calibration: Calibration::Waiting("no camera_info received yet".into()),
            images: 0,
            rejected: 0,
            last_reject: None,
            last_stamp_ns: None,
            intrinsics: None,
            arrivals: VecDeque::new(),
        }
    }

    /// The latest valid `camera_info`.
    pub fn info(&self) -> Option<&CameraInfo> {
        self.intrinsics.as_ref().map(|i| &i.info)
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

    /// Counts a rejected message and returns its diagnostic text.
    pub(super) fn reject(&mut self, now: Instant, topic: &str, reason: String) -> String {
        self.rejected += 1;
        let text = format!("rejected {topic}: {reason}");
        self.last_reject = Some((now, text.clone()));
        text
    }

    /// Counts an accepted image of `stamp_ns` that arrived at `now`.
    pub(super) fn accepted(&mut self, stamp_ns: i64, now: Instant) {
        self.images += 1;
        self.last_stamp_ns = Some(self.last_stamp_ns.map_or(stamp_ns, |s| s.max(stamp_ns)));
        self.arrivals.push_back(now);
        if self.arrivals.len() > RATE_WINDOW {
            self.arrivals.pop_front();
        }
    }

    /// Takes a `camera_info`: an unusable one is rejected (the previous one stays) and its
    /// diagnostic text returned; the same calibration again is not converted again.
    pub(super) fn set_info(&mut self, info: &CameraInfo, now: Instant) -> Result<(), String> {
        if let Some(known) = self.intrinsics.as_mut().filter(|i| i.same_as(info)) {
            known.info.header.stamp = info.header.stamp;
            return Ok(());
        }
        match Intrinsics::new(&self.name, info) {
            Ok(i) => {
                self.intrinsics = Some(i);
                Ok(())
            }
            Err(reason) => {
                let topic = self.info_topic.clone();
                Err(self.reject(now, &topic, reason))
            }
        }
    }

    /// The TF frame of the camera's latest valid `camera_info` (`None` before one came).
    pub(super) fn frame_id(&self) -> Option<String> {
        let info = &self.intrinsics.as_ref()?.info;
        Some(info.header.frame_id.trim_start_matches('/').to_string())
    }

    /// The camera's model for an image of `size`; the error says why the camera cannot be
    /// used at that size.
    pub(super) fn model_for(&mut self, size: (u32, u32)) -> Result<CameraModel, String> {
        match self.intrinsics.as_mut() {
            Some(i) => i.model_for(&self.name, size),
            None => Err(format!("no camera_info on {}", self.info_topic)),
        }
    }

    /// The narrowest decode of this camera's JPEGs whose focal length still reaches
    /// `min_focal_px` (`None`, full size, before its camera_info).
    pub(super) fn decode_width(&self, min_focal_px: f64) -> Option<u32> {
        let model = &self.intrinsics.as_ref()?.model;
        let (fx, width) = (model.fx, f64::from(model.width));
        if !(fx.is_finite() && fx > 0.0 && width >= 1.0 && min_focal_px.is_finite()) {
            return None;
        }
        let scale = (min_focal_px / fx).min(1.0);
        Some((width * scale).ceil().max(1.0) as u32)
    }
}
