//! Helpers of the node tests: tiny simulated drives as bags, the node as a child process,
//! and the same bag mapped offline through [`Ingest`] and the pipeline.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

use genmapping::bag::Bag;
use genmapping::frontend::ingest::{ImageMsg, Ingest, Job};
use genmapping::frontend::worker::run_job;
use genmapping::geometry::Rig;
use genmapping::grid::BevGrid;
use genmapping::params::NodeParams;
use genmapping::pipeline::{MapOutput, Pipeline, PipelineConfig};
use genmapping::sim::bag_out::ImageFormat;
use genmapping::sim::{SimBagWriter, Simulator, procedural};
use genmapping::vectorize::VectorizeConfig;
use genmapping_msgs::sensor_msgs::{CameraInfo, CompressedImage, Image, NavSatFix};
use genmapping_msgs::tf2_msgs::TFMessage;

use crate::workspace_root;

/// The nuScenes rig at `w`×`h` (all its cameras are landscape).
pub fn small_rig(w: u32, h: u32) -> Rig {
    let rig = Rig::load(&workspace_root().join("params/rigs/nuscenes.yaml")).expect("nuscenes rig");
    rig.resized(&vec![(w, h); rig.cameras.len()])
        .expect("resized rig")
}

/// Writes a procedural drive of `frames` frames through `rig` into the bag directory `dir`.
pub fn sim_bag(dir: &Path, rig: &Rig, frames: usize, seed: u64) -> PathBuf {
    let period = genmapping::sim::DEFAULT_FRAME_PERIOD_S;
    let world = procedural::generate(seed, frames as f64 * period * 11.0 + 20.0);
    let sim = Simulator::new(world, rig, BevGrid::default(), period, seed, None);
    let mut bag = SimBagWriter::create(dir, rig, ImageFormat::Raw).expect("creating the bag");
    for k in 0..frames {
        bag.write_frame(&sim.frame(k)).expect("writing a frame");
    }
    bag.finish().expect("finishing the bag")
}

/// The arguments that start the node on loopback with the shipped params file, then `extra`
/// `-p`/`-r` arguments.
pub fn node_args(extra: &[&str]) -> Vec<String> {
    let mut a = vec![
        "--ros-args".to_string(),
        "--params-file".into(),
        workspace_root()
            .join("params/genmapping.yaml")
            .display()
            .to_string(),
        "-p".into(),
        "dds.interfaces:=[lo]".into(),
    ];
    a.extend(extra.iter().map(|s| s.to_string()));
    a
}

/// A child process that is stopped with SIGTERM when dropped; its stderr goes to a file.
pub struct ChildProcess {
    child: Child,
    log: PathBuf,
    name: String,
}

impl ChildProcess {
    /// Starts `exe args` with stderr (and stdout) in `<dir>/<name>.log`.
    pub fn start(name: &str, exe: &Path, args: &[String], dir: &Path) -> Self {
        let log = dir.join(format!("{name}.log"));
        let out = File::create(&log).expect("log file");
        let err = out.try_clone().expect("log file");
        let child = Command::new(exe)
            .args(args)
            .current_dir(workspace_root())
            .env(
                "RUST_LOG",
                "info,rustdds=error,ros2_client=warn,ros2_client::rosout=off",
            )
            .stdout(Stdio::from(out))
            .stderr(Stdio::from(err))
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {}: {e}", exe.display()));
        Self {
            child,
            log,
            name: name.to_string(),
        }
    }

    /// The process's output so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Panics (with its log) if the process has exited.
    pub fn assert_running(&mut self) {
        if let Ok(Some(status)) = self.child.try_wait() {
            panic!("{} exited early ({status}):\n{}", self.name, self.log());
        }
    }

    /// Sends SIGTERM and waits up to `timeout`; returns whether it exited with status 0.
    pub fn terminate(&mut self, timeout: Duration) -> bool {
        if let Ok(Some(status)) = self.child.try_wait() {
            return status.success();
        }
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if let Ok(Some(status)) = self.child.try_wait() {
                return status.success();
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
        false
    }

    /// Waits for the process to exit by itself, up to `timeout`; its success.
    pub fn wait(&mut self, timeout: Duration) -> Option<bool> {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if let Ok(Some(status)) = self.child.try_wait() {
                return Some(status.success());
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        None
    }
}

impl Drop for ChildProcess {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Messages received on `rx` within `timeout` until `done` says enough.
pub fn collect<T>(
    rx: &Receiver<T>,
    timeout: Duration,
    mut done: impl FnMut(&[T]) -> bool,
) -> Vec<T> {
    let end = Instant::now() + timeout;
    let mut out = Vec::new();
    while !done(&out) {
        let left = end.saturating_duration_since(Instant::now());
        if left.is_zero() {
            break;
        }
        match rx.recv_timeout(left.min(Duration::from_millis(200))) {
            Ok(m) => out.push(m),
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
        }
    }
    out
}

/// The frames the node makes of a bag's messages, in bag order, through the node's own input
/// state ([`Ingest`]): what the node would map if DDS lost nothing.
pub fn offline_jobs(bag: &Path, params: &NodeParams) -> Vec<Job> {
    let topics: Vec<(String, String)> = params
        .cameras
        .iter()
        .map(|c| (params.image_topic(c), params.camera_info_topic(c)))
        .collect();
    let mut ing = Ingest::new(params, topics.clone());
    let bag = Bag::open(bag).expect("bag");
    let now = Instant::now();
    let mut jobs = Vec::new();
    // As the player does: every camera's first camera_info and /tf_static before anything.
    let mut primed = std::collections::HashSet::new();
    for m in bag.messages() {
        let m = m.expect("bag message");
        let topic = &*m.topic;
        if !primed.insert(topic.to_string()) {
            continue;
        }
        if let Some(i) = topics.iter().position(|(_, info)| info == topic) {
            let msg: CameraInfo = m.decode().expect("camera_info");
            ing.camera_info(i, &msg, now)
                .expect("bag calibration is valid");
        } else if topic == "/tf_static" {
            let msg: TFMessage = m.decode().expect("tf");
            assert!(ing.tf(&msg, true).is_empty());
        }
    }
    for m in bag.messages() {
        let m = m.expect("bag message");
        let topic = &*m.topic;
        if let Some(i) = topics.iter().position(|(img, _)| img == topic) {
            let r = if topic.ends_with("/compressed") {
                let msg: CompressedImage = m.decode().expect("image");
                ing.image_msg(i, ImageMsg::Compressed(&msg), now)
            } else {
                let msg: Image = m.decode().expect("image");
                ing.image_msg(i, ImageMsg::Raw(&msg), now)
            };
            jobs.extend(r.expect("bag images are well-formed"));
            continue;
        } else if let Some(i) = topics.iter().position(|(_, info)| info == topic) {
            let msg: CameraInfo = m.decode().expect("camera_info");
            ing.camera_info(i, &msg, now)
                .expect("bag calibration is valid");
        } else if topic == "/tf" || topic == "/tf_static" {
            let msg: TFMessage = m.decode().expect("tf");
            assert!(ing.tf(&msg, topic == "/tf_static").is_empty());
        } else if topic == params.topics.gps {
            let msg: NavSatFix = m.decode().expect("fix");
            ing.fix(&msg, now);
        }
        // As the node: a frame that waited for its heading goes out once it has it.
        jobs.extend(ing.poll(now));
    }
    jobs.extend(ing.flush());
    jobs
}

/// The pipeline of the node's parameters (no OSM prior unless configured).
pub fn pipeline(params: &NodeParams) -> Pipeline {
    let osm = params.osm.map_file.as_ref().map(|p| {
        genmapping::osm::OsmPrior::load(
            p,
            &genmapping::osm::OsmPriorConfig {
                highways: params.osm.highways.clone(),
                thickness_cells: params.osm.thickness_cells,
            },
        )
        .expect("OSM map")
    });
    Pipeline::load(
        &params.model,
        params.grid.bev_grid().expect("grid"),
        params.ipm.plane_height,
        PipelineConfig {
            osm: osm.map(Into::into),
            vectorize: VectorizeConfig::default(),
        },
    )
    .expect("loading the model")
}

/// Maps every job offline.
pub fn offline_outputs(pipeline: &mut Pipeline, jobs: &[Job]) -> Vec<MapOutput> {
    jobs.iter()
        .map(|j| run_job(pipeline, j).expect("offline frame"))
        .collect()
}

/// The node's parameters as [`node_args`] gives them (without the process).
pub fn node_params(extra: &[&str]) -> NodeParams {
    let mut argv = vec!["genmapping_node".to_string()];
    argv.extend(node_args(extra));
    let parsed = genmapping::params::parse_args(argv).expect("node arguments");
    let id = parsed
        .ros
        .identity(genmapping::params::NODE_NAME, "/")
        .expect("identity");
    parsed.ros.node_params(&id).expect("node parameters")
}

/// One recorded frame's input messages, by camera.
#[derive(Debug, Clone)]
pub struct RecordedFrame {
    /// One image per camera (raw), in camera order.
    pub images: Vec<Image>,
    /// The GPS fix of the frame.
    pub fix: Option<NavSatFix>,
    /// The `/tf` message of the frame (map → base_link).
    pub tf: Option<TFMessage>,
}

/// A sim bag in memory: calibration and frames, to publish with new stamps and faults.
#[derive(Debug, Clone)]
pub struct Recording {
    /// Camera names, in params order.
    pub cameras: Vec<String>,
    /// The latest `camera_info` per camera.
    pub infos: Vec<CameraInfo>,
    /// The `/tf_static` message.
    pub tf_static: TFMessage,
    /// The frames.
    pub frames: Vec<RecordedFrame>,
}

/// Sets a header stamp in place.
fn restamp(h: &mut genmapping_msgs::std_msgs::Header, stamp_ns: i64) {
    h.stamp = genmapping_msgs::builtin_interfaces::Time::from_nanos(stamp_ns);
}

impl Recording {
    /// Reads a raw-image sim bag for `cameras` (topic `/<cam>/…`).
    pub fn read(bag: &Path, cameras: &[String]) -> Self {
        let bag = Bag::open(bag).expect("bag");
        let mut infos: Vec<Option<CameraInfo>> = vec![None; cameras.len()];
        let mut tf_static = None;
        let mut frames: Vec<RecordedFrame> = Vec::new();
        let mut by_stamp: std::collections::BTreeMap<i64, usize> = Default::default();
        let mut frame_of = |stamp: i64, frames: &mut Vec<RecordedFrame>| -> usize {
            *by_stamp.entry(stamp).or_insert_with(|| {
                frames.push(RecordedFrame {
                    images: Vec::new(),
                    fix: None,
                    tf: None,
                });
                frames.len() - 1
            })
        };
        let mut images: Vec<(i64, usize, Image)> = Vec::new();
        for m in bag.messages() {
            let m = m.expect("bag message");
            let topic = m.topic.to_string();
            if let Some(cam) = cameras
                .iter()
                .position(|c| topic == format!("/{c}/image_raw"))
            {
                let img: Image = m.decode().expect("image");
                images.push((img.header.stamp.as_nanos(), cam, img));
            } else if let Some(cam) = cameras
                .iter()
                .position(|c| topic == format!("/{c}/camera_info"))
            {
                infos[cam] = Some(m.decode().expect("camera_info"));
            } else if topic == "/tf_static" {
                tf_static = Some(m.decode().expect("tf_static"));
            } else if topic == "/tf" {
                let tf: TFMessage = m.decode().expect("tf");
                let stamp = tf
                    .transforms
                    .first()
                    .map_or(0, |t| t.header.stamp.as_nanos());
                let k = frame_of(stamp, &mut frames);
                frames[k].tf = Some(tf);
            } else if topic == "/gps/fix" {
                let fix: NavSatFix = m.decode().expect("fix");
                let k = frame_of(fix.header.stamp.as_nanos(), &mut frames);
                frames[k].fix = Some(fix);
            }
        }
        images.sort_by_key(|(s, c, _)| (*s, *c));
        for (stamp, _, img) in images {
            let k = frame_of(stamp, &mut frames);
            frames[k].images.push(img);
        }
        Self {
            cameras: cameras.to_vec(),
            infos: infos
                .into_iter()
                .map(|i| i.expect("every camera has camera_info"))
                .collect(),
            tf_static: tf_static.expect("the bag has /tf_static"),
            frames,
        }
    }
}

/// Publishes a [`Recording`] as the node's inputs, frame by frame, with chosen stamps.
pub struct FramePublisher {
    /// The peer (for further publishers or subscriptions).
    pub peer: genmapping::ros::peer::Peer,
    images: Vec<ros2_pub::Publisher<Image>>,
    infos: Vec<ros2_pub::Publisher<CameraInfo>>,
    tf_static: ros2_pub::Publisher<TFMessage>,
    tf: ros2_pub::Publisher<TFMessage>,
    gps: ros2_pub::Publisher<NavSatFix>,
}

/// The publisher type, through the library (the tests crate does not import ros2-client).
pub mod ros2_pub {
    pub use genmapping::ros::peer::Publisher;
}

impl FramePublisher {
    /// Publishers for every input topic of `cameras` on loopback.
    pub fn new(name: &str, cameras: &[String]) -> Self {
        use genmapping::frontend::topics::QosKind;
        let mut peer =
            genmapping::ros::peer::Peer::new(name, 0, &["lo".to_string()]).expect("DDS peer");
        let images = cameras
            .iter()
            .map(|c| {
                peer.publisher(&format!("/{c}/image_raw"), QosKind::Sensor)
                    .expect("publisher")
            })
            .collect();
        let infos = cameras
            .iter()
            .map(|c| {
                peer.publisher(&format!("/{c}/camera_info"), QosKind::Sensor)
                    .expect("publisher")
            })
            .collect();
        let tf_static = peer
            .publisher("/tf_static", QosKind::TfStatic)
            .expect("publisher");
        let tf = peer.publisher("/tf", QosKind::Tf).expect("publisher");
        let gps = peer
            .publisher("/gps/fix", QosKind::Sensor)
            .expect("publisher");
        Self {
            peer,
            images,
            infos,
            tf_static,
            tf,
            gps,
        }
    }

    /// Waits until the node subscribes to every image topic; false on timeout.
    pub fn wait_for_node(&self, timeout: Duration) -> bool {
        let end = Instant::now() + timeout;
        self.images.iter().all(|p| {
            self.peer
                .wait_subscribed(p, end.saturating_duration_since(Instant::now()))
        })
    }

    /// Publishes `/tf_static`.
    pub fn send_tf_static(&self, tf: &TFMessage) {
        let _ = self.tf_static.publish(tf.clone());
    }

    /// Publishes one GPS fix.
    pub fn send_fix(&self, fix: &NavSatFix) {
        let _ = self.gps.publish(fix.clone());
    }

    /// Publishes one raw image on camera `cam`'s topic as it is.
    pub fn send_image(&self, cam: usize, img: &Image) {
        let _ = self.images[cam].publish(img.clone());
    }

    /// Publishes frame `k` of `rec` stamped `stamp_ns`: camera_info, `/tf`, the fix (unless
    /// `fix` overrides it) and the images of every camera not in `skip`.
    pub fn send_frame(
        &self,
        rec: &Recording,
        k: usize,
        stamp_ns: i64,
        skip: &[usize],
        fix: Option<&NavSatFix>,
    ) {
        let f = &rec.frames[k % rec.frames.len()];
        for (i, info) in rec.infos.iter().enumerate() {
            let mut info = info.clone();
            restamp(&mut info.header, stamp_ns);
            let _ = self.infos[i].publish(info);
        }
        if let Some(tf) = &f.tf {
            let mut tf = tf.clone();
            for t in &mut tf.transforms {
                restamp(&mut t.header, stamp_ns);
            }
            let _ = self.tf.publish(tf);
        }
        if let Some(fix) = fix.or(f.fix.as_ref()) {
            let mut fix = fix.clone();
            restamp(&mut fix.header, stamp_ns);
            let _ = self.gps.publish(fix);
        }
        // Topics have no order between them on the wire: let the calibration land first, or
        // the node maps the frame without the cameras whose camera_info is late.
        std::thread::sleep(Duration::from_millis(100));
        for (i, img) in f.images.iter().enumerate() {
            if skip.contains(&i) {
                continue;
            }
            let mut img = img.clone();
            restamp(&mut img.header, stamp_ns);
            let _ = self.images[i].publish(img);
        }
    }
}

/// Writes the weights of a freshly initialised `lite` network to `<dir>/lite.bpk` (so that the
/// node tests do not hang on the shipped weights) and returns the `-p model.weights:=…` value for the node.
pub fn weights_param(dir: &Path) -> String {
    let path = dir.join("lite.bpk");
    let cfg = genmapping::model::NetworkConfig::named("lite").expect("lite config");
    let model = genmapping::model::MapModel::untrained(cfg);
    genmapping::model::infer::save_weights(model.network(), &path).expect("saving weights");
    format!("model.weights:={}", path.display())
}
