//! The running node on ros2-client: subscriptions feed [`Ingest`], synced frames go through a
//! one-place mailbox to the inference thread, which publishes the maps; the main task serves
//! diagnostics, parameter changes and shutdown.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicI64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use futures::StreamExt;
use genmapping_msgs::RosMessage;
use genmapping_msgs::builtin_interfaces::Time;
use genmapping_msgs::diagnostic_msgs::DiagnosticArray;
use genmapping_msgs::genmapping::{MapElementArray, Timing};
use genmapping_msgs::nav_msgs::OccupancyGrid;
use genmapping_msgs::sensor_msgs::{CameraInfo, CompressedImage, Image, NavSatFix};
use genmapping_msgs::tf2_msgs::TFMessage;
use genmapping_msgs::visualization_msgs::MarkerArray;
use ros2_client::dds::NodeLoggingHandle;
use ros2_client::log::LogLevel as RosLevel;
use ros2_client::rosout::RosoutRaw;
use ros2_client::{Context, Name, Node, NodeName, Publisher, QosProfile, Subscription};
use serde::Serialize;
use serde::de::DeserializeOwned;
use thiserror::Error;

use super::dds::{self, DdsError};
use super::params::{LIVE_PARAMS, LiveParams, node_options};
use crate::frontend::ingest::{ImageMsg, Ingest, Job, WorkerStatus};
use crate::frontend::topics::{self, QosKind};
use crate::frontend::worker::{self, FrameMessages, LatestSlot, OutputConfig, OutputSink, lock};
use crate::params::{ImageTransport, NameError, NameResolver, NodeIdentity, NodeParams};
use crate::pipeline::Pipeline;

/// How often `/diagnostics` is published.
pub const DIAGNOSTICS_PERIOD: Duration = Duration::from_secs(1);

/// The same warning about one topic is logged at most this often.
const WARN_EVERY: Duration = Duration::from_secs(5);

/// Why the node stopped with an error.
#[derive(Debug, Error)]
pub enum NodeError {
    /// The participant could not be made.
    #[error(transparent)]
    Dds(#[from] DdsError),
    /// A topic name does not resolve.
    #[error("topic name: {0}")]
    Name(#[from] NameError),
    /// ros2-client refused a name, node, topic, publisher or subscription.
    #[error("{what}: {reason}")]
    Create {
        /// What was being created.
        what: String,
        /// ros2-client's reason.
        reason: String,
    },
    /// The async runtime or a thread could not start.
    #[error("runtime: {0}")]
    Runtime(String),
}

fn create_err(what: impl Into<String>) -> impl FnOnce(String) -> NodeError {
    let what = what.into();
    move |reason| NodeError::Create { what, reason }
}

/// What the node needs besides the pipeline.
#[derive(Debug, Clone)]
pub struct NodeSetup {
    /// Name and namespace.
    pub identity: NodeIdentity,
    /// Topic name resolution with the remaps.
    pub resolver: NameResolver,
    /// The validated parameters.
    pub params: NodeParams,
    /// DDS domain.
    pub domain_id: u16,
}

/// The QoS profile of a kind.
fn qos(kind: QosKind) -> QosProfile {
    match kind {
        QosKind::Sensor => dds::sensor_qos(),
        QosKind::TfStatic => dds::tf_static_qos(),
        QosKind::Tf => dds::tf_qos(),
        QosKind::Map => dds::map_qos(),
        QosKind::Diagnostics => dds::diagnostics_qos(),
    }
}

/// Logs to tracing and `/rosout`, at most once per [`WARN_EVERY`] per key.
struct Log {
    handle: NodeLoggingHandle,
    name: String,
    last: Mutex<HashMap<String, Instant>>,
}

impl Log {
    fn write(&self, level: RosLevel, msg: &str) {
        match level {
            RosLevel::Info | RosLevel::Debug => tracing::info!("{msg}"),
            RosLevel::Warn => tracing::warn!("{msg}"),
            _ => tracing::error!("{msg}"),
        }
        // rosout_raw writes its own tracing line too, under ros2_client::rosout, which the
        // binaries' default filter turns off so each line shows once.
        self.handle.rosout_raw(
            ros2_client::builtin_interfaces::Time::now(),
            level,
            &self.name,
            msg,
            file!(),
            "genmapping_node",
            line!(),
        );
    }

    fn info(&self, msg: &str) {
        self.write(RosLevel::Info, msg);
    }

    fn warn(&self, msg: &str) {
        self.write(RosLevel::Warn, msg);
    }

    /// A warning about `key`, throttled so a flood of bad messages cannot flood the log.
    fn warn_throttled(&self, key: &str, msg: &str) {
        let now = Instant::now();
        let mut last = lock(&self.last);
        if last
            .get(key)
            .is_some_and(|t| now.saturating_duration_since(*t) < WARN_EVERY)
        {
            return;
        }
        last.insert(key.to_string(), now);
        drop(last);
        self.warn(msg);
    }
}

/// The publishers of the maps, used from the inference thread.
struct DdsSink {
    grids: [Publisher<OccupancyGrid>; 3],
    elements: Publisher<MapElementArray>,
    markers: Publisher<MarkerArray>,
    ipm: Publisher<Image>,
    osm_prior: Publisher<OccupancyGrid>,
    timing: Publisher<Timing>,
    log: Arc<Log>,
}

impl DdsSink {
    fn check<M: std::fmt::Debug>(&self, topic: &str, r: ros2_client::WriteResult<(), M>) {
        if let Err(e) = r {
            self.log
                .warn_throttled(topic, &format!("publishing {topic} failed: {e:?}"));
        }
    }
}

impl OutputSink for DdsSink {
    fn frame(&mut self, msgs: FrameMessages) {
        let [g1, g2, g3] = msgs.grids;
        for ((_, topic), (p, g)) in topics::GRID_TOPICS
            .iter()
            .zip(self.grids.iter().zip([g1, g2, g3]))
        {
            let r = p.publish(g);
            self.check(topic, r);
        }
        let r = self.elements.publish(msgs.elements);
        self.check(topics::ELEMENTS_TOPIC, r);
        let r = self.markers.publish(msgs.markers);
        self.check(topics::MARKERS_TOPIC, r);
        if let Some(img) = msgs.ipm {
            let r = self.ipm.publish(img);
            self.check(topics::IPM_TOPIC, r);
        }
        if let Some(g) = msgs.osm_prior {
            let r = self.osm_prior.publish(g);
            self.check(topics::OSM_PRIOR_TOPIC, r);
        }
    }

    fn timing(&mut self, t: Timing) {
        let r = self.timing.publish(t);
        self.check(topics::TIMING_TOPIC, r);
    }
}

/// Node-side helpers that create typed topics.
struct Builder<'a> {
    node: &'a mut Node,
    context: &'a Context,
    node_name: &'a NodeName,
    resolver: &'a NameResolver,
}

impl Builder<'_> {
    fn topic<M: RosMessage>(
        &mut self,
        name: &str,
        kind: QosKind,
    ) -> Result<(ros2_client::dds::rustdds::Topic, String), NodeError> {
        let resolved = self.resolver.resolve(name)?;
        let ros_name = Name::parse(&resolved)
            .map_err(|e| create_err(format!("topic {resolved}"))(e.to_string()))?;
        let topic = dds::create_topic(
            self.context,
            self.node_name,
            &ros_name,
            dds::type_name(M::TYPE_NAME),
            &qos(kind),
        )
        .map_err(create_err(format!("topic {resolved}")))?;
        Ok((topic, resolved))
    }

    fn subscribe<M: RosMessage + 'static>(
        &mut self,
        name: &str,
        kind: QosKind,
    ) -> Result<(Subscription<M>, String), NodeError> {
        let (topic, resolved) = self.topic::<M>(name, kind)?;
        let sub = self
            .node
            .create_subscription::<M>(&topic, Some(qos(kind)))
            .map_err(|e| create_err(format!("subscription {resolved}"))(e.to_string()))?;
        Ok((sub, resolved))
    }

    fn publish<M: RosMessage + Serialize>(
        &mut self,
        name: &str,
        kind: QosKind,
    ) -> Result<Publisher<M>, NodeError> {
        let (topic, resolved) = self.topic::<M>(name, kind)?;
        self.node
            .create_publisher::<M>(&topic, Some(qos(kind)))
            .map_err(|e| create_err(format!("publisher {resolved}"))(e.to_string()))
    }
}

/// Runs `handle` on every message of `sub` until the stream ends.
fn spawn_reader<M, F>(
    rt: &tokio::runtime::Handle,
    sub: Subscription<M>,
    log: Arc<Log>,
    topic: String,
    mut handle: F,
) -> tokio::task::JoinHandle<()>
where
    M: DeserializeOwned + Send + Sync + 'static,
    F: FnMut(M) + Send + 'static,
{
    rt.spawn(async move {
        let stream = sub.async_stream();
        futures::pin_mut!(stream);
        while let Some(r) = stream.next().await {
            match r {
                Ok((msg, _info)) => handle(msg),
                // An undecodable sample (wrong type under the right name, truncated CDR).
                Err(e) => log.warn_throttled(&topic, &format!("rejected {topic}: {e:?}")),
            }
        }
    })
}

/// Everything shared between the tasks and the worker.
#[derive(Clone)]
struct Shared {
    ingest: Arc<Mutex<Ingest>>,
    slot: Arc<LatestSlot<Job>>,
    log: Arc<Log>,
}

impl Shared {
    fn deliver(&self, jobs: impl IntoIterator<Item = Job>) {
        for job in jobs {
            self.slot.put(job);
        }
    }
}

/// Runs the node until SIGINT or SIGTERM.
pub fn run(setup: NodeSetup, pipeline: Pipeline, status: WorkerStatus) -> Result<(), NodeError> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .thread_name("genmapping-dds")
        .build()
        .map_err(|e| NodeError::Runtime(e.to_string()))?;
    let handle = rt.handle().clone();
    rt.block_on(run_async(setup, pipeline, status, handle))
}

/// Starts the node on `rt`, serves it until SIGINT or SIGTERM, then shuts it down in order.
async fn run_async(
    setup: NodeSetup,
    pipeline: Pipeline,
    status: WorkerStatus,
    rt: tokio::runtime::Handle,
) -> Result<(), NodeError> {
    let NodeSetup {
        identity,
        resolver,
        params,
        domain_id,
    } = setup;
    let context = dds::context(domain_id, &params.dds.interfaces)?;
    let live = LiveParams::new(params.clone());
    let node_name = NodeName::new(&identity.namespace, &identity.name)
        .map_err(|e| create_err(format!("node {}", identity.fqn()))(e.to_string()))?;
    let (mut node, log) = start_node(&context, &node_name, &identity, &live, &rt)?;
    let shared = shared_state(&params, &resolver, &log)?;

    let mut wiring = Wiring {
        b: Builder {
            node: &mut node,
            context: &context,
            node_name: &node_name,
            resolver: &resolver,
        },
        rt: &rt,
        shared: &shared,
        params: &params,
        readers: Vec::new(),
    };
    for (i, cam) in params.cameras.iter().enumerate() {
        wiring.subscribe_camera(i, cam)?;
    }
    wiring.subscribe_gps(&pipeline)?;
    wiring.subscribe_tf()?;
    let (sink, diagnostics) = wiring.publishers()?;
    let readers = wiring.readers;

    let controls = Controls::new(&params, status);
    let worker = start_worker(&params, pipeline, sink, &shared.slot, &controls)?;
    log.info(&format!(
        "{} up: {} cameras ({}), domain {domain_id}, interfaces [{}]",
        identity.fqn(),
        params.cameras.len(),
        params.image_transport.as_str(),
        params.dds.interfaces.join(", ")
    ));

    let running = Running {
        diagnostics,
        node,
        context,
        readers,
        worker,
        live,
        shared,
        controls,
        fqn: identity.fqn(),
    };
    running.serve().await?;
    running.shut_down().await;
    Ok(())
}

/// Creates the node, its log and the task that spins it.
fn start_node(
    context: &Context,
    node_name: &NodeName,
    identity: &NodeIdentity,
    live: &LiveParams,
    rt: &tokio::runtime::Handle,
) -> Result<(Node, Arc<Log>), NodeError> {
    let mut node = context
        .new_node(node_name.clone(), node_options(live))
        .map_err(|e| create_err(format!("node {}", identity.fqn()))(e.to_string()))?;
    let log = Arc::new(Log {
        handle: node.logging_handle(),
        name: identity.fqn(),
        last: Mutex::new(HashMap::new()),
    });
    let spinner = node
        .spinner()
        .map_err(|e| create_err("spinner")(e.to_string()))?;
    rt.spawn(async move {
        if let Err(e) = spinner.spin().await {
            tracing::error!("spinner stopped: {e:?}");
        }
    });
    Ok((node, log))
}

/// The ingest over the resolved image and camera-info topics, the mailbox and the log.
fn shared_state(
    params: &NodeParams,
    resolver: &NameResolver,
    log: &Arc<Log>,
) -> Result<Shared, NodeError> {
    let mut image_topics = Vec::new();
    for cam in &params.cameras {
        image_topics.push((
            resolver.resolve(&params.image_topic(cam))?,
            resolver.resolve(&params.camera_info_topic(cam))?,
        ));
    }
    Ok(Shared {
        ingest: Arc::new(Mutex::new(Ingest::new(params, image_topics))),
        slot: Arc::new(LatestSlot::default()),
        log: Arc::clone(log),
    })
}

/// Creates the node's subscriptions, with a reader task each, and its publishers.
struct Wiring<'a> {
    b: Builder<'a>,
    rt: &'a tokio::runtime::Handle,
    shared: &'a Shared,
    params: &'a NodeParams,
    readers: Vec<tokio::task::JoinHandle<()>>,
}

impl Wiring<'_> {
    /// Subscribes to `name` and starts its reader task; `handler` is given the resolved topic
    /// name and returns what handles each message.
    fn listen<M, F>(
        &mut self,
        name: &str,
        kind: QosKind,
        handler: impl FnOnce(String) -> F,
    ) -> Result<(), NodeError>
    where
        M: RosMessage + DeserializeOwned + Send + Sync + 'static,
        F: FnMut(M) + Send + 'static,
    {
        let (sub, topic) = self.b.subscribe::<M>(name, kind)?;
        let handle = handler(topic.clone());
        let log = Arc::clone(&self.shared.log);
        self.readers
            .push(spawn_reader(self.rt, sub, log, topic, handle));
        Ok(())
    }

    /// Camera `i`'s images, in the configured transport, and its camera info.
    fn subscribe_camera(&mut self, i: usize, cam: &str) -> Result<(), NodeError> {
        let params = self.params;
        let s = self.shared.clone();
        let image_topic = params.image_topic(cam);
        match params.image_transport {
            ImageTransport::Raw => self.listen(&image_topic, QosKind::Sensor, |t| {
                move |m: Image| image(&s, i, &t, ImageMsg::Raw(&m))
            })?,
            ImageTransport::Compressed => self.listen(&image_topic, QosKind::Sensor, |t| {
                move |m: CompressedImage| image(&s, i, &t, ImageMsg::Compressed(&m))
            })?,
        }
        let s = self.shared.clone();
        self.listen(&params.camera_info_topic(cam), QosKind::Sensor, |t| {
            move |m: CameraInfo| {
                let r = lock(&s.ingest).camera_info(i, &m, Instant::now());
                if let Err(e) = r {
                    s.log.warn_throttled(&t, &e);
                }
            }
        })
    }

    /// The GPS fixes, which also drive the OSM tile prefetch.
    fn subscribe_gps(&mut self, pipeline: &Pipeline) -> Result<(), NodeError> {
        let s = self.shared.clone();
        // Fixes drive prefetch too, so tiles ahead are asked for between frames.
        let tiles = pipeline.osm().and_then(|o| o.tiles()).cloned();
        let grid = pipeline.grid();
        let params = self.params;
        self.listen(&params.topics.gps, QosKind::Sensor, |_| {
            move |m: NavSatFix| {
                let mut ing = lock(&s.ingest);
                ing.fix(&m, Instant::now());
                let ready = ing.poll(Instant::now());
                let pose = ing.latest_pose();
                drop(ing);
                s.deliver(ready);
                if let (Some(t), Some(pose)) = (&tiles, pose) {
                    t.update_fix(&pose, &grid);
                }
            }
        })
    }

    /// The dynamic and the static transforms.
    fn subscribe_tf(&mut self) -> Result<(), NodeError> {
        for (name, kind, is_static) in [
            (topics::TF_TOPIC, QosKind::Tf, false),
            (topics::TF_STATIC_TOPIC, QosKind::TfStatic, true),
        ] {
            let s = self.shared.clone();
            self.listen(name, kind, |t| {
                move |m: TFMessage| {
                    let mut ing = lock(&s.ingest);
                    let errors = ing.tf(&m, is_static);
                    // A frame that waited for its heading may have it now.
                    let ready = ing.poll(Instant::now());
                    drop(ing);
                    s.deliver(ready);
                    for e in errors {
                        s.log.warn_throttled(&t, &e);
                    }
                }
            })?;
        }
        Ok(())
    }

    /// The map publishers for the inference thread, and `/diagnostics` for the main loop.
    fn publishers(&mut self) -> Result<(DdsSink, Publisher<DiagnosticArray>), NodeError> {
        let b = &mut self.b;
        let grids = [
            b.publish::<OccupancyGrid>(topics::GRID_TOPICS[0].1, QosKind::Map)?,
            b.publish::<OccupancyGrid>(topics::GRID_TOPICS[1].1, QosKind::Map)?,
            b.publish::<OccupancyGrid>(topics::GRID_TOPICS[2].1, QosKind::Map)?,
        ];
        let sink = DdsSink {
            grids,
            elements: b.publish(topics::ELEMENTS_TOPIC, QosKind::Map)?,
            markers: b.publish(topics::MARKERS_TOPIC, QosKind::Map)?,
            ipm: b.publish(topics::IPM_TOPIC, QosKind::Map)?,
            osm_prior: b.publish(topics::OSM_PRIOR_TOPIC, QosKind::Map)?,
            timing: b.publish(topics::TIMING_TOPIC, QosKind::Map)?,
            log: Arc::clone(&self.shared.log),
        };
        let diagnostics: Publisher<DiagnosticArray> =
            b.publish(topics::DIAGNOSTICS_TOPIC, QosKind::Diagnostics)?;
        Ok((sink, diagnostics))
    }
}

/// What the main loop and the inference thread both read or write.
struct Controls {
    worker_status: Arc<Mutex<WorkerStatus>>,
    debug_ipm: Arc<AtomicBool>,
    debug_osm_prior: Arc<AtomicBool>,
    /// ROS time − wall time, refreshed by the main loop, so the worker can stamp latency in
    /// simulated time without holding the node.
    clock_offset: Arc<AtomicI64>,
}

impl Controls {
    /// The debug switches as `params` sets them, and no clock offset yet.
    fn new(params: &NodeParams, status: WorkerStatus) -> Self {
        Controls {
            worker_status: Arc::new(Mutex::new(status)),
            debug_ipm: Arc::new(AtomicBool::new(params.publish.debug_ipm)),
            debug_osm_prior: Arc::new(AtomicBool::new(params.publish.debug_osm_prior)),
            clock_offset: Arc::new(AtomicI64::new(0)),
        }
    }
}

/// Starts the inference thread: it takes jobs from `slot` and publishes through `sink`.
fn start_worker(
    params: &NodeParams,
    pipeline: Pipeline,
    sink: DdsSink,
    slot: &Arc<LatestSlot<Job>>,
    controls: &Controls,
) -> Result<std::thread::JoinHandle<()>, NodeError> {
    let slot = Arc::clone(slot);
    let status = Arc::clone(&controls.worker_status);
    let cfg = OutputConfig {
        frame_id: params.frames.base_link.clone(),
        plane_height: params.ipm.plane_height,
        debug_ipm: Arc::clone(&controls.debug_ipm),
        debug_osm_prior: Arc::clone(&controls.debug_osm_prior),
        has_osm: pipeline.has_osm(),
    };
    let offset = Arc::clone(&controls.clock_offset);
    std::thread::Builder::new()
        .name("genmapping-infer".into())
        .spawn(move || {
            let mut sink = sink;
            let now = move || wall_ns() + offset.load(Ordering::Relaxed);
            worker::work(&slot, pipeline, &mut sink, &cfg, &status, &now);
        })
        .map_err(|e| NodeError::Runtime(e.to_string()))
}

/// The started node, what the main loop serves and what shutting down takes apart.
struct Running {
    diagnostics: Publisher<DiagnosticArray>,
    node: Node,
    context: Context,
    readers: Vec<tokio::task::JoinHandle<()>>,
    worker: std::thread::JoinHandle<()>,
    live: LiveParams,
    shared: Shared,
    controls: Controls,
    fqn: String,
}

impl Running {
    /// The main loop: once a period diagnostics and parameter changes, until SIGINT or SIGTERM.
    async fn serve(&self) -> Result<(), NodeError> {
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
            .map_err(|e| NodeError::Runtime(e.to_string()))?;
        let mut tick = tokio::time::interval(DIAGNOSTICS_PERIOD);
        loop {
            tokio::select! {
                _ = tokio::signal::ctrl_c() => break,
                _ = term.recv() => break,
                _ = tick.tick() => self.serve_period().await,
            }
        }
        Ok(())
    }

    /// One period: the clock offset, parameter changes, overdue frames and `/diagnostics`.
    async fn serve_period(&self) {
        let Controls {
            worker_status,
            debug_ipm,
            debug_osm_prior,
            clock_offset,
        } = &self.controls;
        let shared = &self.shared;
        let ros_now = self.node.time_now().to_nanos();
        clock_offset.store(ros_now - wall_ns(), Ordering::Relaxed);
        apply_changes(&self.live, shared, [debug_ipm, debug_osm_prior]);
        // A frame whose heading never came goes out once its wait is over.
        let ready = lock(&shared.ingest).poll(Instant::now());
        shared.deliver(ready);
        let report = {
            let ws = lock(worker_status).clone();
            lock(&shared.ingest).diagnostics(
                &self.fqn,
                Time::from_nanos(ros_now),
                Instant::now(),
                &ws,
            )
        };
        if let Err(e) = self.diagnostics.async_publish(report).await {
            shared.log.warn_throttled(
                topics::DIAGNOSTICS_TOPIC,
                &format!("publishing /diagnostics failed: {e:?}"),
            );
        }
    }

    /// Stops the readers, the spinner and the worker, then lets go of DDS in order.
    async fn shut_down(self) {
        let Running {
            diagnostics,
            node,
            context,
            readers,
            worker,
            shared,
            ..
        } = self;
        shared.log.info("shutting down");
        shared.slot.close();
        // Readers go before the participant, so RustDDS can retire them in order.
        for r in &readers {
            r.abort();
        }
        for r in readers {
            let _ = r.await;
        }
        node.stop_spinner();
        // The worker finishes the frame it is on; its publishers go with it.
        let joined = tokio::task::spawn_blocking(move || worker.join()).await;
        if !matches!(joined, Ok(Ok(()))) {
            tracing::error!("the inference thread ended abnormally");
        }
        drop(diagnostics);
        drop(node);
        drop(context);
    }
}

/// An image message: decode, add, hand a completed frame to the worker; rejections logged.
fn image(s: &Shared, cam: usize, topic: &str, msg: ImageMsg<'_>) {
    let (min_width, max_pixels) = {
        let ing = lock(&s.ingest);
        (ing.decode_width(cam), ing.max_image_pixels())
    };
    let t = Instant::now();
    // Decoded outside the lock: the other cameras' tasks must not wait for a JPEG.
    let decoded =
        msg.decode_at_least(min_width, max_pixels)
            .map(|rgb| crate::frontend::ingest::Decoded {
                rgb,
                decode_ms: t.elapsed().as_secs_f64() * 1e3,
            });
    let r = lock(&s.ingest).image(cam, msg.stamp_ns(), decoded, Instant::now());
    match r {
        Ok(job) => s.deliver(job),
        Err(e) => s.log.warn_throttled(topic, &e),
    }
}

/// Applies `ros2 param set` changes: the live ones now, the others named as needing a restart.
fn apply_changes(
    live: &LiveParams,
    shared: &Shared,
    [debug_ipm, debug_osm_prior]: [&AtomicBool; 2],
) {
    let changed = live.take_changes();
    if changed.is_empty() {
        return;
    }
    let current = lock(&live.current).clone();
    lock(&shared.ingest).update_params(&current);
    debug_ipm.store(current.publish.debug_ipm, Ordering::Relaxed);
    debug_osm_prior.store(current.publish.debug_osm_prior, Ordering::Relaxed);
    for key in changed {
        if LIVE_PARAMS.contains(&key.as_str()) || key == "use_sim_time" {
            shared
                .log
                .info(&format!("parameter {key} changed; in effect now"));
        } else {
            shared.log.warn(&format!(
                "parameter {key} changed; takes effect after a restart"
            ));
        }
    }
}

/// Wall-clock time, ns since the epoch.
fn wall_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}
