//! A small synchronous ROS 2 peer on ros2-client: publish and subscribe typed topics from
//! plain (non-async) code, and play a bag onto DDS. The node's own tests, the bag player and
//! anyone feeding the node without a ROS install use it.

use std::path::Path;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use futures::StreamExt;
use genmapping_msgs::RosMessage;
use genmapping_msgs::builtin_interfaces::Time;
use genmapping_msgs::sensor_msgs::{CameraInfo, CompressedImage, Image, NavSatFix};
use genmapping_msgs::tf2_msgs::TFMessage;
/// The publisher type of [`Peer::publisher`].
pub use ros2_client::Publisher;
use ros2_client::{Context, Name, Node, NodeName, NodeOptions};
use serde::Serialize;
use serde::de::DeserializeOwned;
use thiserror::Error;

use super::dds::{self, DdsError};
use crate::bag::{Bag, BagError};
use crate::frontend::topics::{self, QosKind};

/// Why the peer failed.
#[derive(Debug, Error)]
pub enum PeerError {
    /// The participant could not be made.
    #[error(transparent)]
    Dds(#[from] DdsError),
    /// ros2-client refused to create something.
    #[error("{what}: {reason}")]
    Create {
        /// What was being created.
        what: String,
        /// Why.
        reason: String,
    },
    /// The bag could not be read.
    #[error(transparent)]
    Bag(#[from] BagError),
    /// The async runtime could not start.
    #[error("runtime: {0}")]
    Runtime(String),
}

fn create(what: impl Into<String>, reason: impl std::fmt::Debug) -> PeerError {
    PeerError::Create {
        what: what.into(),
        reason: format!("{reason:?}"),
    }
}

/// The QoS profile of a kind.
pub fn qos_profile(kind: QosKind) -> ros2_client::QosProfile {
    match kind {
        QosKind::Sensor => dds::sensor_qos(),
        QosKind::TfStatic => dds::tf_static_qos(),
        QosKind::Tf => dds::tf_qos(),
        QosKind::Map => dds::map_qos(),
        QosKind::Diagnostics => dds::diagnostics_qos(),
    }
}

/// A ROS 2 node with its own runtime, for synchronous code.
pub struct Peer {
    // Field order is drop order: the node before the runtime that serves it, the context last.
    node: Node,
    node_name: NodeName,
    rt: tokio::runtime::Runtime,
    context: Context,
}

impl Peer {
    /// A node named `name` in the root namespace on `domain`, bound to `interfaces`.
    pub fn new(name: &str, domain: u16, interfaces: &[String]) -> Result<Self, PeerError> {
        let context = dds::context(domain, interfaces)?;
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .map_err(|e| PeerError::Runtime(e.to_string()))?;
        let node_name = NodeName::new("/", name).map_err(|e| create(format!("node {name}"), e))?;
        let mut node = context
            .new_node(node_name.clone(), NodeOptions::new().enable_rosout(false))
            .map_err(|e| create(format!("node {name}"), e))?;
        let spinner = node.spinner().map_err(|e| create("spinner", e))?;
        rt.spawn(async move {
            let _ = spinner.spin().await;
        });
        Ok(Self {
            node,
            node_name,
            rt,
            context,
        })
    }

    fn topic<M: RosMessage>(
        &mut self,
        name: &str,
        kind: QosKind,
    ) -> Result<ros2_client::dds::rustdds::Topic, PeerError> {
        let n = Name::parse(name).map_err(|e| create(format!("topic {name}"), e))?;
        dds::create_topic(
            &self.context,
            &self.node_name,
            &n,
            dds::type_name(M::TYPE_NAME),
            &qos_profile(kind),
        )
        .map_err(|e| create(format!("topic {name}"), e))
    }

    /// A publisher on the absolute topic `name`.
    pub fn publisher<M: RosMessage + Serialize>(
        &mut self,
        name: &str,
        kind: QosKind,
    ) -> Result<Publisher<M>, PeerError> {
        let t = self.topic::<M>(name, kind)?;
        self.node
            .create_publisher(&t, Some(qos_profile(kind)))
            .map_err(|e| create(format!("publisher {name}"), e))
    }

    /// Subscribes to the absolute topic `name`; messages arrive on the returned channel.
    pub fn subscribe<M>(
        &mut self,
        name: &str,
        kind: QosKind,
    ) -> Result<mpsc::Receiver<M>, PeerError>
    where
        M: RosMessage + DeserializeOwned + Send + Sync + 'static,
    {
        let t = self.topic::<M>(name, kind)?;
        let sub = self
            .node
            .create_subscription::<M>(&t, Some(qos_profile(kind)))
            .map_err(|e| create(format!("subscription {name}"), e))?;
        let (tx, rx) = mpsc::channel();
        let topic = name.to_string();
        self.rt.spawn(async move {
            let stream = sub.async_stream();
            futures::pin_mut!(stream);
            while let Some(r) = stream.next().await {
                match r {
                    Ok((m, _)) => {
                        if tx.send(m).is_err() {
                            break;
                        }
                    }
                    Err(e) => tracing::warn!("{topic}: {e:?}"),
                }
            }
        });
        Ok(rx)
    }

    /// Waits until `p` has at least one matched subscription; false on timeout.
    pub fn wait_subscribed<M: Serialize>(&self, p: &Publisher<M>, timeout: Duration) -> bool {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if p.get_subscription_count(&self.node) > 0 {
                return true;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        false
    }
}

/// One `rcl_interfaces` service call from `peer`: waits for the server, sends, waits for the
/// answer, all within `timeout`.
fn call<Req, Resp>(
    peer: &mut Peer,
    service: &str,
    type_name: &str,
    req: Req,
    timeout: Duration,
) -> Result<Resp, PeerError>
where
    Req: ros2_client::Message + Clone + 'static,
    Resp: ros2_client::Message + 'static,
{
    let name = Name::parse(service).map_err(|e| create(format!("service {service}"), e))?;
    // The parameter servers' own QoS (ros2-client: publisher default, keep last 1).
    let qos = ros2_client::QosProfile::publisher_default()
        .history(ros2_client::qos::History::KeepLast { depth: 1 });
    let client = peer
        .node
        .create_client::<Req, Resp>(
            ros2_client::ServiceMapping::Enhanced,
            &name,
            &ros2_client::ServiceTypeName::new("rcl_interfaces", type_name),
            qos.clone(),
            qos,
        )
        .map_err(|e| create(format!("client {service}"), e))?;
    let node = &peer.node;
    peer.rt
        .block_on(async {
            tokio::time::timeout(timeout, async {
                // ros2-client's wait re-reads the match state only when a match event
                // reaches it (its event channel is 8 deep and drops when full). Under load it
                // sometimes never woke: node_params hung in it in 3 of 65 runs beside 8 busy
                // loops. A fresh wait reads the state at once, so start one every 250 ms.
                let poll = Duration::from_millis(250);
                while tokio::time::timeout(poll, client.wait_for_service(node))
                    .await
                    .is_err()
                {}
                // The server's reply writer can match this client's reply reader only after
                // the request went out, and a reply sent to nobody is lost (seen under load):
                // ask again, with growing patience, until an answer comes. The calls are
                // idempotent (list, get, or set to the same value).
                let mut patience = Duration::from_millis(500);
                loop {
                    let call = client.async_call_service(req.clone());
                    if let Ok(answer) = tokio::time::timeout(patience, call).await {
                        break answer;
                    }
                    patience = (patience * 2).min(Duration::from_secs(4));
                }
            })
            .await
        })
        .map_err(|_| create(format!("call {service}"), "no answer within the timeout"))?
        .map_err(|e| create(format!("call {service}"), e))
}

impl Peer {
    /// `ros2 param list`: the names declared on the node `node` (fully qualified).
    pub fn list_parameters(
        &mut self,
        node: &str,
        timeout: Duration,
    ) -> Result<Vec<String>, PeerError> {
        use ros2_client::rcl_interfaces::{ListParametersRequest, ListParametersResponse};
        let r: ListParametersResponse = call(
            self,
            &format!("{node}/list_parameters"),
            "ListParameters",
            ListParametersRequest {
                prefixes: Vec::new(),
                depth: 0,
            },
            timeout,
        )?;
        Ok(r.result.names)
    }

    /// `ros2 param get`: the values of `names` on `node` (`None`: not set).
    pub fn get_parameters(
        &mut self,
        node: &str,
        names: &[&str],
        timeout: Duration,
    ) -> Result<Vec<Option<crate::params::ParamValue>>, PeerError> {
        use ros2_client::rcl_interfaces::{GetParametersRequest, GetParametersResponse};
        let r: GetParametersResponse = call(
            self,
            &format!("{node}/get_parameters"),
            "GetParameters",
            GetParametersRequest {
                names: names.iter().map(|n| n.to_string()).collect(),
            },
            timeout,
        )?;
        Ok(r.values
            .into_iter()
            .map(|v| super::params::from_ros(&v.into()))
            .collect())
    }

    /// `ros2 param set`: `Ok(Ok(()))` when the node took the value, `Ok(Err(reason))` when
    /// it refused it.
    pub fn set_parameter(
        &mut self,
        node: &str,
        name: &str,
        value: &crate::params::ParamValue,
        timeout: Duration,
    ) -> Result<Result<(), String>, PeerError> {
        use ros2_client::parameters::raw;
        use ros2_client::rcl_interfaces::{SetParametersRequest, SetParametersResponse};
        let r: SetParametersResponse = call(
            self,
            &format!("{node}/set_parameters"),
            "SetParameters",
            SetParametersRequest {
                parameter: vec![raw::Parameter {
                    name: name.to_string(),
                    value: super::params::to_ros(value).into(),
                }],
            },
            timeout,
        )?;
        match r.results.first() {
            Some(res) if res.successful => Ok(Ok(())),
            Some(res) => Ok(Err(res.reason.clone())),
            None => Ok(Err("the node answered with no result".into())),
        }
    }
}

/// How to play a bag.
#[derive(Debug, Clone)]
pub struct PlayOptions {
    /// Speed factor over the recorded timing (1: real time).
    pub rate: f64,
    /// Wait this long for the first subscriber of each input topic before sending anything
    /// (best-effort samples sent before discovery are lost).
    pub wait_for_subscribers: Duration,
    /// Topics to leave out.
    pub skip: Vec<String>,
    /// Play the bag again and again until this much time has passed (zero: once). Each round's
    /// stamps are shifted past the previous round's, so the receiver sees one long drive.
    pub loop_for: Duration,
}

impl Default for PlayOptions {
    fn default() -> Self {
        Self {
            rate: 1.0,
            wait_for_subscribers: Duration::from_secs(20),
            skip: Vec::new(),
            loop_for: Duration::ZERO,
        }
    }
}

/// What was played.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlayStats {
    /// Messages published.
    pub published: u64,
    /// Messages of types the player does not know (ground truth, …), not published.
    pub skipped: u64,
    /// Times the bag was played.
    pub rounds: u64,
}

enum AnyPublisher {
    Image(Publisher<Image>),
    Compressed(Publisher<CompressedImage>),
    Info(Publisher<CameraInfo>),
    Fix(Publisher<NavSatFix>),
    Tf(Publisher<TFMessage>),
}

/// `stamp` moved by `offset_ns` (saturating at the ends of the message's range).
fn shifted(stamp: Time, offset_ns: i64) -> Time {
    if offset_ns == 0 {
        return stamp;
    }
    Time::from_nanos(stamp.as_nanos().saturating_add(offset_ns))
}

impl AnyPublisher {
    /// Publishes `msg` with every header stamp moved by `offset_ns`.
    fn publish(&self, msg: &crate::bag::RawMessage, offset_ns: i64) -> Result<(), BagError> {
        // A write error of one sample is not fatal to the playback (the receiver degrades too).
        match self {
            AnyPublisher::Image(p) => {
                let mut m = msg.decode::<Image>()?;
                m.header.stamp = shifted(m.header.stamp, offset_ns);
                let _ = p.publish(m);
            }
            AnyPublisher::Compressed(p) => {
                let mut m = msg.decode::<CompressedImage>()?;
                m.header.stamp = shifted(m.header.stamp, offset_ns);
                let _ = p.publish(m);
            }
            AnyPublisher::Info(p) => {
                let mut m = msg.decode::<CameraInfo>()?;
                m.header.stamp = shifted(m.header.stamp, offset_ns);
                let _ = p.publish(m);
            }
            AnyPublisher::Fix(p) => {
                let mut m = msg.decode::<NavSatFix>()?;
                m.header.stamp = shifted(m.header.stamp, offset_ns);
                let _ = p.publish(m);
            }
            AnyPublisher::Tf(p) => {
                let mut m = msg.decode::<TFMessage>()?;
                for t in &mut m.transforms {
                    t.header.stamp = shifted(t.header.stamp, offset_ns);
                }
                let _ = p.publish(m);
            }
        }
        Ok(())
    }

    fn matched(&self, peer: &Peer, timeout: Duration) -> bool {
        match self {
            AnyPublisher::Image(p) => peer.wait_subscribed(p, timeout),
            AnyPublisher::Compressed(p) => peer.wait_subscribed(p, timeout),
            AnyPublisher::Info(p) => peer.wait_subscribed(p, timeout),
            AnyPublisher::Fix(p) => peer.wait_subscribed(p, timeout),
            AnyPublisher::Tf(p) => peer.wait_subscribed(p, timeout),
        }
    }
}

/// Publishes the node's input topics of a bag (images, camera_info, GPS, TF) in log-time
/// order at `rate`; other topics are skipped.
pub fn play_bag(peer: &mut Peer, bag: &Path, opts: &PlayOptions) -> Result<PlayStats, PeerError> {
    let bag = Bag::open(bag)?;
    let mut pubs = std::collections::HashMap::new();
    for t in bag.topics() {
        if opts.skip.contains(&t.name) {
            continue;
        }
        let p = match t.type_name.as_str() {
            n if n == Image::TYPE_NAME => {
                AnyPublisher::Image(peer.publisher(&t.name, QosKind::Sensor)?)
            }
            n if n == CompressedImage::TYPE_NAME => {
                AnyPublisher::Compressed(peer.publisher(&t.name, QosKind::Sensor)?)
            }
            n if n == CameraInfo::TYPE_NAME => {
                AnyPublisher::Info(peer.publisher(&t.name, QosKind::Sensor)?)
            }
            n if n == NavSatFix::TYPE_NAME => {
                AnyPublisher::Fix(peer.publisher(&t.name, QosKind::Sensor)?)
            }
            n if n == TFMessage::TYPE_NAME => {
                let kind = if t.name == topics::TF_STATIC_TOPIC {
                    QosKind::TfStatic
                } else {
                    QosKind::Tf
                };
                AnyPublisher::Tf(peer.publisher(&t.name, kind)?)
            }
            _ => continue,
        };
        pubs.insert(t.name.clone(), p);
    }
    let end = Instant::now() + opts.wait_for_subscribers;
    for (name, p) in &pubs {
        let left = end.saturating_duration_since(Instant::now());
        if !p.matched(peer, left) {
            tracing::warn!("{name}: no subscriber after waiting; playing anyway");
        }
    }
    // Calibration first: topics have no order between them on the wire, and images that
    // arrive before their camera_info are mapped without that camera. camera_info is best
    // effort, and a sample sent while the subscriber's side of the match is still being
    // discovered is dropped (a writer can see its reader before the reader sees the writer),
    // so the first calibration goes out three times; the node keeps the latest one.
    for _ in 0..3 {
        let mut primed = std::collections::HashSet::new();
        for m in bag.messages() {
            let m = m?;
            let calibration =
                m.topic.ends_with("/camera_info") || &*m.topic == topics::TF_STATIC_TOPIC;
            if calibration
                && primed.insert(m.topic.to_string())
                && let Some(p) = pubs.get(&*m.topic)
            {
                p.publish(&m, 0)?;
            }
        }
        std::thread::sleep(Duration::from_millis(150));
    }
    std::thread::sleep(Duration::from_millis(150));
    let mut stats = PlayStats::default();
    let start = Instant::now();
    let mut first: Option<u64> = None;
    // A round after the first starts one frame period (taken as 100 ms) after the bag's end.
    let round_ns = bag.duration_ns().saturating_add(100_000_000);
    loop {
        let offset_ns = i64::try_from(round_ns.saturating_mul(stats.rounds)).unwrap_or(i64::MAX);
        for m in bag.messages() {
            let m = m?;
            let Some(p) = pubs.get(&*m.topic) else {
                stats.skipped += 1;
                continue;
            };
            // Static transforms hold for ever: once is enough.
            if stats.rounds > 0 && &*m.topic == topics::TF_STATIC_TOPIC {
                continue;
            }
            let t0 = *first.get_or_insert(m.log_time_ns);
            if opts.rate > 0.0 && opts.rate.is_finite() {
                let since = m.log_time_ns.saturating_sub(t0) as f64 + offset_ns as f64;
                let due = Duration::from_secs_f64(since / 1e9 / opts.rate);
                if let Some(wait) = due.checked_sub(start.elapsed()) {
                    std::thread::sleep(wait);
                }
            }
            p.publish(&m, offset_ns)?;
            stats.published += 1;
        }
        stats.rounds += 1;
        if start.elapsed() >= opts.loop_for {
            return Ok(stats);
        }
    }
}
