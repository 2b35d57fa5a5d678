//! Offline replay: a recorded bag through the node's own input state ([`Ingest`]: decoding,
//! calibration, TF, camera-set sync) and the [`Pipeline`], every output topic written into a
//! new bag, with the inputs' TF, so that Foxglove or `ros2 bag play` shows what the node would
//! have published. With ground-truth topics in the bag (`genmapping sim --bag`), the frames
//! are scored as `genmapping eval` scores a dataset.
//!
//! Unlike the live node, replay maps every complete camera set (nothing is dropped for being
//! late): `rate` only holds playback back to that multiple of real time.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use genmapping_msgs::RosMessage;
use genmapping_msgs::diagnostic_msgs::DiagnosticArray;
use genmapping_msgs::genmapping::{MapElementArray, Timing};
use genmapping_msgs::nav_msgs::OccupancyGrid;
use genmapping_msgs::sensor_msgs::{CameraInfo, CompressedImage, Image, NavSatFix};
use genmapping_msgs::tf2_msgs::TFMessage;
use genmapping_msgs::visualization_msgs::MarkerArray;
use thiserror::Error;

use super::ingest::{ImageMsg, Ingest, Job, WorkerStatus};
use super::topics::OSM_PRIOR_TOPIC;
use super::topics::{DIAGNOSTICS_TOPIC, ELEMENTS_TOPIC, GRID_TOPICS, IPM_TOPIC, MARKERS_TOPIC};
use super::topics::{TF_STATIC_TOPIC, TF_TOPIC, TIMING_TOPIC};
use super::tracker::ElementTracker;
use super::worker::{FrameMessages, OutputConfig, OutputSink, map_job};
use crate::bag::{Bag, BagError, BagWriter, Qos, RawMessage, RawTopic, Topic};
use crate::classes::{ELEMENT_CLASS_NAMES, ElementClass, NUM_CLASSES};
pub use crate::eval::metrics::Latency;
use crate::eval::metrics::{ApEvaluator, ApReport, IouAccumulator, IouReport};
use crate::params::{ImageTransport, NODE_NAME, NodeIdentity, NodeParams, expand_name};
use crate::pipeline::{MapOutput, Pipeline};
use crate::real::bag_out::LABELLED_CLASSES_KEY;
use crate::sim::dataset::GT_UNLABELLED;
use crate::vectorize::VectorElement;

/// Ground-truth class grid written by `genmapping sim --bag`.
pub const GT_SEMANTIC_TOPIC: &str = "/ground_truth/semantic";
/// Ground-truth elements written by `genmapping sim --bag`.
pub const GT_ELEMENTS_TOPIC: &str = "/ground_truth/elements";

/// Why a replay stopped.
#[derive(Debug, Error)]
pub enum ReplayError {
    /// Reading the input or writing the output bag failed.
    #[error(transparent)]
    Bag(#[from] BagError),
    /// The bag has none of the configured camera topics.
    #[error(
        "{bag}: none of the camera topics {wanted:?} (raw or compressed) is in the bag; \
         its topics: {have:?}"
    )]
    NoCameras {
        /// The input bag.
        bag: PathBuf,
        /// The image topics looked for.
        wanted: Vec<String>,
        /// The bag's topics.
        have: Vec<String>,
    },
    /// A configured name is not a valid ROS name.
    #[error("topic name: {0}")]
    Name(String),
    /// The bag's ground truth is on another grid than the node maps on.
    #[error(
        "{bag}: ground truth at {stamp_ns} ns is a {cols}×{rows} grid, the node maps on \
         {want_cols}×{want_rows}: set grid.* to the ground truth's grid"
    )]
    TruthGrid {
        /// The input bag.
        bag: PathBuf,
        /// Stamp of the ground-truth message.
        stamp_ns: i64,
        /// Its columns.
        cols: usize,
        /// Its rows.
        rows: usize,
        /// The node's columns.
        want_cols: usize,
        /// The node's rows.
        want_rows: usize,
    },
    /// The bag's ground-truth metadata cannot be used.
    #[error("{bag}: {reason}")]
    TruthMetadata {
        /// The input bag.
        bag: PathBuf,
        /// Why.
        reason: String,
    },
}

/// How to replay.
#[derive(Debug, Clone, Default)]
pub struct ReplayOptions {
    /// Hold playback to this multiple of real time (`None`: as fast as the model allows).
    pub rate: Option<f64>,
    /// Write `~/debug/ipm` too (large: one RGB image per frame).
    pub debug_ipm: bool,
}

/// What a replay did.
#[derive(Debug, Clone)]
pub struct ReplayReport {
    /// The output bag directory.
    pub out: PathBuf,
    /// Frames mapped and written.
    pub frames: u64,
    /// Frames the pipeline refused (with the first reason).
    pub failed: u64,
    /// The first pipeline failure, if any.
    pub first_failure: Option<String>,
    /// Input messages rejected (undecodable, malformed image, bad calibration).
    pub rejected: u64,
    /// The first rejection, naming topic and reason.
    pub first_rejection: Option<String>,
    /// Camera sets dropped by the synchronizer (incomplete sets overtaken by newer ones).
    pub sync_dropped: u64,
    /// Frames mapped with at least one camera missing.
    pub degraded: u64,
    /// Frames whose OSM prior was empty.
    pub without_prior: u64,
    /// Duration of the input bag, seconds.
    pub bag_s: f64,
    /// Wall time of the replay, seconds.
    pub wall_s: f64,
    /// Whole-pipeline latency per frame (prior, model, vectorization).
    pub latency: Latency,
    /// Forward-pass latency per frame.
    pub forward: Latency,
    /// Scores against the bag's ground truth, when it has some.
    pub scores: Option<Scores>,
}

impl ReplayReport {
    /// Bag time over wall time (> 1: faster than real time).
    pub fn speed(&self) -> f64 {
        if self.wall_s > 0.0 {
            self.bag_s / self.wall_s
        } else {
            0.0
        }
    }
}

/// Scores of the mapped frames against ground truth.
#[derive(Debug, Clone)]
pub struct Scores {
    /// Frames that had ground truth at their stamp.
    pub frames: u64,
    /// Semantic IoU (HDMapNet convention).
    pub iou: IouReport,
    /// Vector AP (Chamfer thresholds 0.5/1.0/1.5 m).
    pub ap: ApReport,
}

/// One mapped frame, for callers that render or check it.
pub struct FrameRecord<'a> {
    /// The frame as the pipeline received it.
    pub job: &'a Job,
    /// What the pipeline made of it.
    pub out: &'a MapOutput,
    /// The ground-truth class grid at the frame's stamp, if the bag has one.
    pub gt: Option<&'a [u8]>,
    /// The ground-truth elements at the frame's stamp, if the bag has them.
    pub gt_elements: Option<&'a [VectorElement]>,
}

/// The output topics of a replay, as the node publishes them.
struct Outputs {
    grids: [Topic<OccupancyGrid>; 3],
    elements: Topic<MapElementArray>,
    markers: Topic<MarkerArray>,
    ipm: Option<Topic<Image>>,
    osm_prior: Option<Topic<OccupancyGrid>>,
    timing: Topic<Timing>,
    diagnostics: Topic<DiagnosticArray>,
    tf: Option<RawTopic>,
    tf_static: Option<RawTopic>,
}

/// The replay's [`OutputSink`]: the node's messages written into the output bag at the log
/// time of the message that completed the frame.
struct BagSink {
    w: BagWriter,
    outputs: Outputs,
    log_ns: u64,
    /// The first write that failed since the last [`BagSink::check`].
    error: Option<BagError>,
}

impl BagSink {
    /// Writes one message, keeping the first error for [`BagSink::check`].
    fn write<T: serde::Serialize>(&mut self, topic: Topic<T>, msg: &T) {
        if self.error.is_none()
            && let Err(e) = self.w.write(&topic, self.log_ns, msg)
        {
            self.error = Some(e);
        }
    }

    /// The first failed write since the last check, as the replay's error.
    fn check(&mut self) -> Result<(), ReplayError> {
        self.error.take().map_or(Ok(()), |e| Err(e.into()))
    }
}

impl OutputSink for BagSink {
    fn frame(&mut self, msgs: FrameMessages) {
        let o = &self.outputs;
        let (grids, elements, markers, ipm, osm) =
            (o.grids, o.elements, o.markers, o.ipm, o.osm_prior);
        for (topic, grid) in grids.into_iter().zip(&msgs.grids) {
            self.write(topic, grid);
        }
        self.write(elements, &msgs.elements);
        self.write(markers, &msgs.markers);
        if let (Some(topic), Some(img)) = (ipm, &msgs.ipm) {
            self.write(topic, img);
        }
        if let (Some(topic), Some(g)) = (osm, &msgs.osm_prior) {
            self.write(topic, g);
        }
    }

    fn timing(&mut self, t: Timing) {
        self.write(self.outputs.timing, &t);
    }
}

fn resolve(name: &str) -> Result<String, ReplayError> {
    let node = NodeIdentity {
        name: NODE_NAME.to_string(),
        namespace: "/".to_string(),
    };
    expand_name(name, &node).map_err(|e| ReplayError::Name(e.to_string()))
}

/// One ground-truth grid of a bag: class ids, [`GT_UNLABELLED`] where the bag says −1.
struct TruthGrid {
    cols: usize,
    rows: usize,
    cells: Vec<u8>,
}

/// Ground truth of a bag by stamp (`genmapping sim --bag`, `genmapping nuscenes --bag`, …).
#[derive(Default)]
struct Truth {
    semantic: std::collections::BTreeMap<i64, TruthGrid>,
    elements: HashMap<i64, Vec<VectorElement>>,
    /// Which of divider, ped_crossing, boundary the ground truth labels.
    labelled: [bool; 3],
}

impl Truth {
    fn read(bag: &Bag) -> Result<Self, ReplayError> {
        let mut t = Truth {
            labelled: labelled_classes(bag)?,
            ..Truth::default()
        };
        if bag.topic(GT_SEMANTIC_TOPIC).is_some() {
            for m in bag.typed::<OccupancyGrid>(GT_SEMANTIC_TOPIC)? {
                let g = m?.message;
                // −1 (unknown, as OccupancyGrid has it) and anything that is no class id are
                // cells the ground truth does not label: never scored.
                let cells = g
                    .data
                    .iter()
                    .map(|&v| {
                        u8::try_from(v)
                            .ok()
                            .filter(|&c| usize::from(c) < NUM_CLASSES)
                            .unwrap_or(GT_UNLABELLED)
                    })
                    .collect();
                t.semantic.insert(
                    g.header.stamp.as_nanos(),
                    TruthGrid {
                        cols: g.info.width as usize,
                        rows: g.info.height as usize,
                        cells,
                    },
                );
            }
        }
        if bag.topic(GT_ELEMENTS_TOPIC).is_some() {
            for m in bag.typed::<MapElementArray>(GT_ELEMENTS_TOPIC)? {
                let a = m?.message;
                let elements = a
                    .elements
                    .iter()
                    // An id that names no class cannot be scored: AP leaves it out.
                    .filter_map(|e| {
                        Some(VectorElement {
                            class: ElementClass::from_id(e.class_id)?,
                            points: e.points.iter().map(|p| [p.x, p.y]).collect(),
                            closed: e.closed,
                            confidence: 1.0,
                        })
                    })
                    .collect();
                t.elements.insert(a.header.stamp.as_nanos(), elements);
            }
        }
        Ok(t)
    }

    /// The ground truth nearest `stamp` within `slop_ns`, with its stamp.
    fn nearest(&self, stamp: i64, slop_ns: i64) -> Option<(i64, &TruthGrid)> {
        let lo = stamp.saturating_sub(slop_ns);
        let hi = stamp.saturating_add(slop_ns);
        self.semantic
            .range(lo..=hi)
            .min_by_key(|(s, _)| s.abs_diff(stamp))
            .map(|(s, g)| (*s, g))
    }
}

/// The classes a bag's ground truth labels, from its `metadata.yaml` (all three when it does
/// not say).
fn labelled_classes(bag: &Bag) -> Result<[bool; 3], ReplayError> {
    let Some(list) = bag
        .metadata()
        .and_then(|m| m.custom_data.as_ref())
        .and_then(|c| c.get(LABELLED_CLASSES_KEY))
    else {
        return Ok([true; 3]);
    };
    let mut labelled = [false; 3];
    for name in list.split(',').map(str::trim).filter(|n| !n.is_empty()) {
        let k = ELEMENT_CLASS_NAMES.iter().position(|c| *c == name).ok_or_else(|| {
            ReplayError::TruthMetadata {
                bag: bag.path().to_path_buf(),
                reason: format!(
                    "custom_data {LABELLED_CLASSES_KEY} names {name:?}, not one of {ELEMENT_CLASS_NAMES:?}"
                ),
            }
        })?;
        labelled[k] = true;
    }
    Ok(labelled)
}

/// Picks the image transport the bag was recorded with when the configured one is absent.
fn transport_for(bag: &Bag, params: &NodeParams) -> Result<NodeParams, ReplayError> {
    let has = |p: &NodeParams| -> Result<bool, ReplayError> {
        for cam in &p.cameras {
            if bag.topic(&resolve(&p.image_topic(cam))?).is_some() {
                return Ok(true);
            }
        }
        Ok(false)
    };
    if has(params)? {
        return Ok(params.clone());
    }
    let mut other = params.clone();
    other.image_transport = match params.image_transport {
        ImageTransport::Raw => ImageTransport::Compressed,
        ImageTransport::Compressed => ImageTransport::Raw,
    };
    if has(&other)? {
        return Ok(other);
    }
    Err(ReplayError::NoCameras {
        bag: bag.path().to_path_buf(),
        wanted: params
            .cameras
            .iter()
            .map(|c| resolve(&params.image_topic(c)))
            .collect::<Result<_, _>>()?,
        have: bag.topics().iter().map(|t| t.name.clone()).collect(),
    })
}

/// Counts a rejected input message and keeps the first reason.
fn reject(report: &mut ReplayReport, text: String) {
    report.rejected += 1;
    tracing::warn!("{text}");
    report.first_rejection.get_or_insert(text);
}

/// Which node input a bag topic is.
#[derive(Debug, Clone, Copy)]
enum Input {
    Image(usize, bool),
    Info(usize),
    Fix,
    Tf(bool),
}

/// Replays `in_bag` through `pipeline` into a new bag at `out_dir` (which must not exist).
/// `on_frame` sees every mapped frame; `progress(done, total)` counts input messages.
///
/// A replay that fails removes the `OUT.partial` it was writing, so that a rerun works; one
/// found there from before (a replay that was killed) is left alone and named by the error.
pub fn replay(
    in_bag: &Path,
    out_dir: &Path,
    params: &NodeParams,
    pipeline: Pipeline,
    opts: &ReplayOptions,
    on_frame: &mut dyn FnMut(&FrameRecord<'_>),
    progress: &mut dyn FnMut(u64, u64),
) -> Result<ReplayReport, ReplayError> {
    let partial = crate::real::writer::partial_of(out_dir);
    let there_before = partial.exists();
    let r = replay_into(in_bag, out_dir, params, pipeline, opts, on_frame, progress);
    if r.is_err()
        && !there_before
        && partial.exists()
        && let Err(e) = std::fs::remove_dir_all(&partial)
    {
        tracing::warn!("cannot remove {}: {e}", partial.display());
    }
    r
}

fn replay_into(
    in_bag: &Path,
    out_dir: &Path,
    params: &NodeParams,
    pipeline: Pipeline,
    opts: &ReplayOptions,
    on_frame: &mut dyn FnMut(&FrameRecord<'_>),
    progress: &mut dyn FnMut(u64, u64),
) -> Result<ReplayReport, ReplayError> {
    let started = Instant::now();
    let bag = Bag::open(in_bag)?;
    let params = transport_for(&bag, params)?;
    let truth = Truth::read(&bag)?;
    // Before anything is written: ground truth on another grid could never be scored.
    check_truth_grid(in_bag, &truth, &pipeline)?;
    let (inputs, cam_topics) = input_topics(&params)?;
    let mut ingest = Ingest::new(&params, cam_topics);
    let mut ctx = Ctx::new(&bag, out_dir, &params, pipeline, opts, truth, on_frame)?;
    // The bag's clock stands in for the wall clock of the node's rate and age figures.
    let clock0 = Instant::now();
    prime_calibration(&bag, &inputs, &mut ingest, params.cameras.len(), clock0)?;

    let total = bag.message_count();
    let mut done = 0u64;
    let mut first_log: Option<u64> = None;
    let play_start = Instant::now();
    let mut messages = bag.messages();
    let mut last = (0u64, clock0);
    loop {
        let Some(m) = messages.next() else {
            // The end of the bag ends the wait of a frame still waiting for its heading.
            let Some(job) = ingest.flush() else { break };
            let (log_ns, now) = last;
            map_frame(&mut ctx, &ingest, job, log_ns, now)?;
            continue;
        };
        let m = m?;
        done += 1;
        progress(done, total);
        let Some(input) = inputs.get(&*m.topic) else {
            continue;
        };
        let t0 = *first_log.get_or_insert(m.log_time_ns);
        let bag_elapsed = Duration::from_nanos(m.log_time_ns.saturating_sub(t0));
        let now = clock0 + bag_elapsed;
        last = (m.log_time_ns, now);
        if let Some(rate) = opts.rate.filter(|r| *r > 0.0 && r.is_finite()) {
            let due = bag_elapsed.div_f64(rate);
            if let Some(wait) = due.checked_sub(play_start.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        for job in take_message(&mut ctx, &mut ingest, *input, &m, now)? {
            map_frame(&mut ctx, &ingest, job, m.log_time_ns, now)?;
        }
    }
    ctx.report.sync_dropped = ingest.sync_dropped();
    ctx.finish(started)
}

/// Refuses ground truth on another grid than the pipeline's: it could never be scored.
fn check_truth_grid(in_bag: &Path, truth: &Truth, pipeline: &Pipeline) -> Result<(), ReplayError> {
    let node_grid = pipeline.grid();
    match truth
        .semantic
        .iter()
        .find(|(_, g)| (g.cols, g.rows) != (node_grid.cols, node_grid.rows))
    {
        Some((&stamp_ns, g)) => Err(ReplayError::TruthGrid {
            bag: in_bag.to_path_buf(),
            stamp_ns,
            cols: g.cols,
            rows: g.rows,
            want_cols: node_grid.cols,
            want_rows: node_grid.rows,
        }),
        None => Ok(()),
    }
}

/// The node's inputs by topic name, and each camera's (image, camera_info) topics.
#[allow(clippy::type_complexity)]
fn input_topics(
    params: &NodeParams,
) -> Result<(HashMap<String, Input>, Vec<(String, String)>), ReplayError> {
    let mut inputs: HashMap<String, Input> = HashMap::new();
    let mut cam_topics = Vec::new();
    for (i, cam) in params.cameras.iter().enumerate() {
        let image = resolve(&params.image_topic(cam))?;
        let info = resolve(&params.camera_info_topic(cam))?;
        let compressed = params.image_transport == ImageTransport::Compressed;
        inputs.insert(image.clone(), Input::Image(i, compressed));
        inputs.insert(info.clone(), Input::Info(i));
        cam_topics.push((image, info));
    }
    inputs.insert(resolve(&params.topics.gps)?, Input::Fix);
    inputs.insert(TF_TOPIC.to_string(), Input::Tf(false));
    inputs.insert(TF_STATIC_TOPIC.to_string(), Input::Tf(true));
    Ok((inputs, cam_topics))
}

impl Outputs {
    /// Adds the node's output topics to `w`, and the TF topics `bag` has (passed through).
    fn add(
        w: &mut BagWriter,
        bag: &Bag,
        pipeline: &Pipeline,
        params: &NodeParams,
        opts: &ReplayOptions,
    ) -> Result<Self, ReplayError> {
        let map_qos = Qos::LATCHED;
        let grids = {
            let mut made = Vec::new();
            for (_, name) in GRID_TOPICS {
                made.push(w.add_topic::<OccupancyGrid>(&resolve(name)?, map_qos)?);
            }
            [made[0], made[1], made[2]]
        };
        let tf_type = TFMessage::TYPE_NAME;
        Ok(Self {
            grids,
            elements: w.add_topic(&resolve(ELEMENTS_TOPIC)?, map_qos)?,
            markers: w.add_topic(&resolve(MARKERS_TOPIC)?, map_qos)?,
            ipm: if opts.debug_ipm {
                Some(w.add_topic(&resolve(IPM_TOPIC)?, Qos::SENSOR)?)
            } else {
                None
            },
            osm_prior: if pipeline.has_osm() && params.publish.debug_osm_prior {
                Some(w.add_topic(&resolve(OSM_PRIOR_TOPIC)?, map_qos)?)
            } else {
                None
            },
            timing: w.add_topic(&resolve(TIMING_TOPIC)?, Qos::RELIABLE_VOLATILE)?,
            diagnostics: w.add_topic(DIAGNOSTICS_TOPIC, Qos::RELIABLE_VOLATILE)?,
            tf: match bag.topic(TF_TOPIC) {
                Some(_) => {
                    Some(w.add_topic_raw(TF_TOPIC, tf_type, Qos::RELIABLE_VOLATILE, None)?)
                }
                None => None,
            },
            tf_static: match bag.topic(TF_STATIC_TOPIC) {
                Some(_) => Some(w.add_topic_raw(TF_STATIC_TOPIC, tf_type, Qos::LATCHED, None)?),
                None => None,
            },
        })
    }
}

/// Calibration first, as `ros2 bag play` and a live system give it: a recording starts with
/// images whose camera_info comes a moment later, and those first images would be mapped
/// without their camera. Takes every camera's first camera_info and the first /tf_static.
fn prime_calibration(
    bag: &Bag,
    inputs: &HashMap<String, Input>,
    ingest: &mut Ingest,
    cameras: usize,
    clock0: Instant,
) -> Result<(), ReplayError> {
    let mut primed = std::collections::HashSet::new();
    for m in bag.messages() {
        let m = m?;
        let input = match inputs.get(&*m.topic) {
            Some(i @ (Input::Info(_) | Input::Tf(true))) => *i,
            _ => continue,
        };
        if !primed.insert(m.topic.to_string()) {
            continue;
        }
        // Faults are counted when the main pass meets the same message again.
        if let Input::Info(cam) = input {
            if let Ok(info) = m.decode::<CameraInfo>() {
                let _ = ingest.camera_info(cam, &info, clock0);
            }
        } else if let Ok(tf) = m.decode::<TFMessage>() {
            let _ = ingest.tf(&tf, true);
        }
        if primed.len() == cameras + 1 {
            break;
        }
    }
    Ok(())
}

/// Feeds one input message to `ingest` (TF also passes through to the output bag); returns the
/// frames it completed. Faults in the message are counted as rejections.
fn take_message(
    ctx: &mut Ctx<'_>,
    ingest: &mut Ingest,
    input: Input,
    m: &RawMessage,
    now: Instant,
) -> Result<Vec<Job>, ReplayError> {
    let report = &mut ctx.report;
    let jobs = match input {
        Input::Image(cam, compressed) => {
            let decoded = if compressed {
                m.decode::<CompressedImage>()
                    .map(|msg| ingest.image_msg(cam, ImageMsg::Compressed(&msg), now))
            } else {
                m.decode::<Image>()
                    .map(|msg| ingest.image_msg(cam, ImageMsg::Raw(&msg), now))
            };
            match decoded {
                Ok(Ok(jobs)) => jobs,
                Ok(Err(text)) => {
                    reject(report, text);
                    Vec::new()
                }
                Err(e) => {
                    reject(report, format!("rejected {}: {e}", m.topic));
                    Vec::new()
                }
            }
        }
        Input::Info(cam) => {
            match m.decode::<CameraInfo>() {
                Ok(info) => {
                    if let Err(text) = ingest.camera_info(cam, &info, now) {
                        reject(report, text);
                    }
                }
                Err(e) => reject(report, format!("rejected {}: {e}", m.topic)),
            }
            Vec::new()
        }
        Input::Fix => {
            match m.decode::<NavSatFix>() {
                Ok(fix) => {
                    // The node says this in its GPS diagnostic; replay has only its log.
                    let before = ingest.gps().problem.clone();
                    ingest.fix(&fix, now);
                    if let Some(p) = &ingest.gps().problem
                        && before.as_ref() != Some(p)
                    {
                        reject(report, format!("{}: {p}", m.topic));
                    }
                }
                Err(e) => reject(report, format!("rejected {}: {e}", m.topic)),
            }
            ingest.poll(now).into_iter().collect()
        }
        Input::Tf(is_static) => {
            match m.decode::<TFMessage>() {
                Ok(tf) => {
                    for text in ingest.tf(&tf, is_static) {
                        reject(report, text);
                    }
                }
                Err(e) => reject(report, format!("rejected {}: {e}", m.topic)),
            }
            let outputs = &ctx.sink.outputs;
            let topic = if is_static {
                outputs.tf_static
            } else {
                outputs.tf
            };
            if let Some(topic) = topic {
                ctx.sink
                    .w
                    .write_raw(topic, m.log_time_ns, m.publish_time_ns, &m.data)?;
            }
            ingest.poll(now).into_iter().collect()
        }
    };
    Ok(jobs)
}

/// What mapping a frame of a replay needs and adds to.
struct Ctx<'a> {
    pipeline: Pipeline,
    report: ReplayReport,
    status: WorkerStatus,
    tracker: ElementTracker,
    cfg: OutputConfig,
    sink: BagSink,
    truth: Truth,
    slop_ns: i64,
    totals: Vec<f64>,
    forwards: Vec<f64>,
    iou: IouAccumulator,
    ap: ApEvaluator,
    scored: u64,
    on_frame: &'a mut dyn FnMut(&FrameRecord<'_>),
}

impl<'a> Ctx<'a> {
    /// A replay of `bag` about to map its first frame, its output bag created at `out_dir`.
    fn new(
        bag: &Bag,
        out_dir: &Path,
        params: &NodeParams,
        pipeline: Pipeline,
        opts: &ReplayOptions,
        truth: Truth,
        on_frame: &'a mut dyn FnMut(&FrameRecord<'_>),
    ) -> Result<Self, ReplayError> {
        let mut w = BagWriter::create(out_dir)?;
        let outputs = Outputs::add(&mut w, bag, &pipeline, params, opts)?;
        let has_osm = pipeline.has_osm();
        let cfg = OutputConfig {
            frame_id: params.frames.base_link.clone(),
            plane_height: params.ipm.plane_height,
            debug_ipm: std::sync::Arc::new(std::sync::atomic::AtomicBool::new(opts.debug_ipm)),
            debug_osm_prior: std::sync::Arc::new(std::sync::atomic::AtomicBool::new(
                params.publish.debug_osm_prior,
            )),
            has_osm,
        };
        let status = WorkerStatus {
            model: "replay".into(),
            osm_loaded: has_osm,
            tiles: pipeline.osm().and_then(|o| o.tiles()).cloned(),
            ..WorkerStatus::default()
        };
        let report = ReplayReport {
            out: out_dir.to_path_buf(),
            frames: 0,
            failed: 0,
            first_failure: None,
            rejected: 0,
            first_rejection: None,
            sync_dropped: 0,
            degraded: 0,
            without_prior: 0,
            bag_s: bag.duration_ns() as f64 * 1e-9,
            wall_s: 0.0,
            latency: Latency::default(),
            forward: Latency::default(),
            scores: None,
        };
        Ok(Self {
            pipeline,
            report,
            status,
            tracker: ElementTracker::default(),
            cfg,
            sink: BagSink {
                w,
                outputs,
                log_ns: 0,
                error: None,
            },
            slop_ns: (params.sync.slop * 1e9).round() as i64,
            totals: Vec::new(),
            forwards: Vec::new(),
            iou: IouAccumulator::with_labelled(truth.labelled),
            ap: ApEvaluator::with_labelled(truth.labelled),
            truth,
            scored: 0,
            on_frame,
        })
    }

    /// Closes the output bag; the report of the replay, which began at `started`.
    fn finish(self, started: Instant) -> Result<ReplayReport, ReplayError> {
        self.sink.w.finish()?;
        let mut report = self.report;
        report.latency = Latency::of(&self.totals);
        report.forward = Latency::of(&self.forwards);
        report.scores = (self.scored > 0).then(|| Scores {
            frames: self.scored,
            iou: self.iou.report(),
            ap: self.ap.report(),
        });
        report.wall_s = started.elapsed().as_secs_f64();
        Ok(report)
    }
}

/// Maps one frame, writes its outputs at `log_ns` and scores it against the ground truth.
fn map_frame(
    ctx: &mut Ctx<'_>,
    ingest: &Ingest,
    job: Job,
    log_ns: u64,
    now: Instant,
) -> Result<(), ReplayError> {
    let Ctx {
        pipeline,
        report,
        status,
        tracker,
        cfg,
        sink,
        truth,
        slop_ns,
        totals,
        forwards,
        iou,
        ap,
        scored,
        on_frame,
    } = ctx;
    let slop_ns = *slop_ns;
    let stamp = job.stamp_ns;
    sink.log_ns = log_ns;
    // The latency a live node would report: its processing time after the stamp.
    let done_ns = |out: &MapOutput| stamp.saturating_add((out.times.total_ms * 1e6) as i64);
    let mapped = map_job(pipeline, &job, tracker, sink, cfg, &done_ns);
    sink.check()?;
    let (out, timing) = match mapped {
        Ok(mapped) => mapped,
        Err(e) => {
            let text = format!("frame at {stamp} ns not mapped: {e}");
            tracing::warn!("{text}");
            report.failed += 1;
            report.first_failure.get_or_insert(text.clone());
            status.last_error = Some(text);
            return Ok(());
        }
    };
    report.frames += 1;
    report.degraded += u64::from(!job.missing.is_empty());
    report.without_prior += u64::from(!out.prior.is_used());
    totals.push(out.times.total_ms);
    forwards.push(out.times.forward_ms);
    status.mapped(&out);
    let node = format!("/{NODE_NAME}");
    let diag = ingest.diagnostics(&node, timing.header.stamp, now, status);
    let diagnostics = sink.outputs.diagnostics;
    sink.write(diagnostics, &diag);
    sink.check()?;

    // Every ground-truth grid was checked against the node's before the first frame.
    let near = truth.nearest(stamp, slop_ns);
    let gt = near.map(|(_, g)| g.cells.as_slice());
    let gt_elements = near
        .and_then(|(s, _)| truth.elements.get(&s))
        .map(Vec::as_slice);
    if let Some(gt) = gt {
        iou.add(&out.classes, gt, None);
        ap.add(&out.elements, gt_elements.unwrap_or_default());
        *scored += 1;
    }
    on_frame(&FrameRecord {
        job: &job,
        out: &out,
        gt,
        gt_elements,
    });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use genmapping_msgs::builtin_interfaces::Time;
    use genmapping_msgs::nav_msgs::MapMetaData;
    use genmapping_msgs::std_msgs::Header;

    fn truth_grid(stamp_ns: i64, data: Vec<i8>) -> OccupancyGrid {
        OccupancyGrid {
            header: Header {
                stamp: Time::from_nanos(stamp_ns),
                frame_id: "base_link".into(),
            },
            info: MapMetaData {
                width: 2,
                height: 2,
                resolution: 0.15,
                ..MapMetaData::default()
            },
            data,
        }
    }

    #[test]
    fn ground_truth_is_matched_within_the_slop_and_unknown_cells_are_unlabelled() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("gt_bag");
        let mut w = BagWriter::create(&dir).unwrap();
        let t: Topic<OccupancyGrid> = w.add_topic(GT_SEMANTIC_TOPIC, Qos::LATCHED).unwrap();
        w.set_custom_data(LABELLED_CLASSES_KEY, "boundary,divider");
        w.write(
            &t,
            1_000_000_000,
            &truth_grid(1_000_000_000, vec![0, 3, -1, 1]),
        )
        .unwrap();
        w.write(
            &t,
            1_300_000_000,
            &truth_grid(1_300_000_000, vec![7, 3, 3, 3]),
        )
        .unwrap();
        w.finish().unwrap();
        let truth = Truth::read(&Bag::open(&dir).unwrap()).unwrap();
        assert_eq!(truth.labelled, [true, false, true]);
        let slop = 100_000_000;
        let (s, g) = truth.nearest(1_040_000_000, slop).unwrap();
        assert_eq!(s, 1_000_000_000);
        assert_eq!(g.cells, vec![0, 3, GT_UNLABELLED, 1]);
        assert_eq!(truth.nearest(1_260_000_000, slop).unwrap().0, 1_300_000_000);
        assert!(
            truth.nearest(1_150_000_000, slop).is_none(),
            "nothing within the slop"
        );
        // A value that is no class id is not scored either.
        assert_eq!(
            truth.nearest(1_300_000_000, 0).unwrap().1.cells[0],
            GT_UNLABELLED
        );
    }

    #[test]
    fn an_unknown_labelled_class_in_the_metadata_is_named() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("gt_bag");
        let mut w = BagWriter::create(&dir).unwrap();
        w.set_custom_data(LABELLED_CLASSES_KEY, "boundary,kerb");
        w.finish().unwrap();
        let err = Truth::read(&Bag::open(&dir).unwrap()).err().unwrap();
        assert!(err.to_string().contains("kerb"), "{err}");
    }

    #[test]
    fn private_names_resolve_under_the_node() {
        assert_eq!(
            resolve("~/map/divider").unwrap(),
            "/genmapping_node/map/divider"
        );
        assert_eq!(resolve("gps/fix").unwrap(), "/gps/fix");
        assert_eq!(resolve("/tf").unwrap(), "/tf");
    }
}
