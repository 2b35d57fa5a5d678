//! The `/diagnostics` report of the node's inputs and worker: one status per camera, then
//! GPS, TF, the OSM prior and its tile sources, and the model.

use std::sync::Arc;
use std::time::{Duration, Instant};

use genmapping_msgs::builtin_interfaces::Time;
use genmapping_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use genmapping_msgs::std_msgs::Header;

use super::Ingest;
use super::calibration::{Calibration, CameraSlot};
use crate::osm::{SourceKind, TileManager};
use crate::pipeline::{MapOutput, PriorState};

/// How recent a rejection must be to turn a status to WARN.
const REJECT_WARN_FOR: Duration = Duration::from_secs(10);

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

/// A status named `{node}: {what}`: OK with message "ok" when there are no problems, else WARN
/// with the problems joined.
fn status_of(
    node: &str,
    what: &str,
    problems: &[String],
    hardware_id: String,
    values: Vec<KeyValue>,
) -> DiagnosticStatus {
    DiagnosticStatus {
        level: if problems.is_empty() {
            DiagnosticStatus::OK
        } else {
            DiagnosticStatus::WARN
        },
        name: format!("{node}: {what}"),
        message: if problems.is_empty() {
            "ok".into()
        } else {
            problems.join("; ")
        },
        hardware_id,
        values,
    }
}

impl Ingest {
    /// The `/diagnostics` report: one status per camera, then GPS, TF, OSM and the model.
    pub fn diagnostics(
        &self,
        node: &str,
        stamp: Time,
        now: Instant,
        worker: &WorkerStatus,
    ) -> DiagnosticArray {
        let mut status: Vec<DiagnosticStatus> = self
            .cameras
            .iter()
            .enumerate()
            .map(|(i, c)| camera_status(node, c, self.sync.is_missing(i), now))
            .collect();
        status.push(self.gps_status(node));
        status.push(self.tf_status(node));
        status.extend(osm_statuses(node, worker, now));
        status.push(self.model_status(node, worker));
        DiagnosticArray {
            header: Header {
                stamp,
                frame_id: String::new(),
            },
            status,
        }
    }

    /// The `gps` status: the latest fix, or why there is none.
    fn gps_status(&self, node: &str) -> DiagnosticStatus {
        let gps = &self.pose.gps;
        let (gps_level, gps_msg) = match (&gps.problem, gps.messages) {
            (_, 0) => (
                DiagnosticStatus::WARN,
                "no GPS message yet: empty prior".to_string(),
            ),
            (Some(p), _) => (DiagnosticStatus::WARN, p.clone()),
            (None, _) => (DiagnosticStatus::OK, "fix".to_string()),
        };
        let (lat, lon) = gps.fix.map_or((String::new(), String::new()), |(_, f)| {
            (format!("{:.7}", f.lat_deg), format!("{:.7}", f.lon_deg))
        });
        DiagnosticStatus {
            level: gps_level,
            name: format!("{node}: gps"),
            message: gps_msg,
            hardware_id: String::new(),
            values: vec![
                kv("messages", gps.messages.to_string()),
                kv("latitude", lat),
                kv("longitude", lon),
                kv(
                    "course_rad",
                    self.pose
                        .course
                        .course()
                        .map_or(String::new(), |c| format!("{c:.4}")),
                ),
            ],
        }
    }

    /// The `tf` status: cameras waiting for their extrinsics, the latest rejection.
    fn tf_status(&self, node: &str) -> DiagnosticStatus {
        let waiting: Vec<&str> = self
            .cameras
            .iter()
            .filter(|c| matches!(c.calibration, Calibration::Waiting(_)) && c.info().is_some())
            .map(|c| c.name.as_str())
            .collect();
        let mut problems = Vec::new();
        if !waiting.is_empty() {
            problems.push(format!("waiting for extrinsics of {}", waiting.join(", ")));
        }
        if let Some(e) = &self.pose.tf_state.last_error {
            problems.push(e.clone());
        }
        let tf = &self.pose.tf_state;
        status_of(
            node,
            "tf",
            &problems,
            String::new(),
            vec![
                kv("transforms", tf.transforms.to_string()),
                kv("rejected", tf.rejected.to_string()),
            ],
        )
    }

    /// The `model` status: the worker's figures, its latest error, the cameras the latest frame
    /// went without.
    fn model_status(&self, node: &str, worker: &WorkerStatus) -> DiagnosticStatus {
        let mut problems = Vec::new();
        if let Some(e) = &worker.last_error {
            problems.push(e.clone());
        }
        if !self.last_frame_missing.is_empty() {
            problems.push(format!(
                "last frame without {}",
                self.last_frame_missing.join(", ")
            ));
        }
        status_of(
            node,
            "model",
            &problems,
            String::new(),
            vec![
                kv("model", worker.model.clone()),
                kv("frames", worker.frames.to_string()),
                kv("frames_synced", self.frames.to_string()),
                kv("frames_dropped", worker.dropped.to_string()),
                kv("sync_dropped", self.sync.dropped().to_string()),
                kv("forward_ms", format!("{:.1}", worker.forward_ms)),
                kv("total_ms", format!("{:.1}", worker.total_ms)),
            ],
        )
    }
}

/// The status of one camera (`missing`: the synchronizer gave up waiting for it).
fn camera_status(node: &str, c: &CameraSlot, missing: bool, now: Instant) -> DiagnosticStatus {
    let mut problems = Vec::new();
    if missing {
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
    if let Some((_, r)) = c
        .last_reject
        .as_ref()
        .filter(|(t, _)| now.saturating_duration_since(*t) < REJECT_WARN_FOR)
    {
        problems.push(r.clone());
    }
    let calibration = match &c.calibration {
        Calibration::Waiting(_) => "waiting",
        Calibration::Tf => "tf",
        Calibration::RigFile => "rig_file",
    };
    status_of(
        node,
        &format!("camera {}", c.name),
        &problems,
        c.name.clone(),
        vec![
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
    )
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
