//! Every topic of the node with its type and QoS: what the node creates, and what the README's
//! topic table is checked against.

use genmapping_msgs::RosMessage;
use genmapping_msgs::diagnostic_msgs::DiagnosticArray;
use genmapping_msgs::genmapping::{MapElementArray, Timing};
use genmapping_msgs::nav_msgs::OccupancyGrid;
use genmapping_msgs::sensor_msgs::{CameraInfo, CompressedImage, Image, NavSatFix};
use genmapping_msgs::tf2_msgs::TFMessage;
use genmapping_msgs::visualization_msgs::MarkerArray;

/// The QoS profiles the node uses (see [`crate::ros::dds`] for the values).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QosKind {
    /// Best effort, volatile, keep last 5.
    Sensor,
    /// Reliable, transient local, keep last 1.
    TfStatic,
    /// Reliable, volatile, keep last 100.
    Tf,
    /// Reliable, transient local, keep last 1.
    Map,
    /// Reliable, volatile, keep last 10.
    Diagnostics,
}

impl QosKind {
    /// The profile in words, as the README writes it.
    pub fn describe(self) -> &'static str {
        match self {
            QosKind::Sensor => "best effort, volatile, keep last 5",
            QosKind::TfStatic | QosKind::Map => "reliable, transient local, keep last 1",
            QosKind::Tf => "reliable, volatile, keep last 100",
            QosKind::Diagnostics => "reliable, volatile, keep last 10",
        }
    }
}

/// Subscribed or published.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// The node subscribes.
    In,
    /// The node publishes.
    Out,
}

/// One topic of the node, its name before resolution (`{camera}`: per camera).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicSpec {
    /// Name as the node asks for it (`~/…` private, `{camera}` per camera).
    pub name: &'static str,
    /// ROS type, `pkg/msg/Type`.
    pub ros_type: &'static str,
    /// Its QoS.
    pub qos: QosKind,
    /// In or out.
    pub direction: Direction,
    /// What it carries.
    pub meaning: &'static str,
}

/// The three class grids, `(class id, topic)`.
pub const GRID_TOPICS: [(usize, &str); 3] = [
    (1, "~/map/divider"),
    (2, "~/map/ped_crossing"),
    (3, "~/map/boundary"),
];

/// Elements topic.
pub const ELEMENTS_TOPIC: &str = "~/map/elements";
/// Markers topic.
pub const MARKERS_TOPIC: &str = "~/map/markers";
/// IPM debug image topic.
pub const IPM_TOPIC: &str = "~/debug/ipm";
/// OSM prior debug grid topic.
pub const OSM_PRIOR_TOPIC: &str = "~/debug/osm_prior";
/// Timing topic.
pub const TIMING_TOPIC: &str = "~/debug/timing";
/// Diagnostics topic.
pub const DIAGNOSTICS_TOPIC: &str = "/diagnostics";
/// Dynamic TF.
pub const TF_TOPIC: &str = "/tf";
/// Static TF.
pub const TF_STATIC_TOPIC: &str = "/tf_static";

/// Every topic, inputs first, with the default image and GPS names (parameters
/// `topics.image`, `topics.camera_info`, `topics.gps`, `image_transport`).
pub fn all_topics() -> Vec<TopicSpec> {
    let mut all = input_topics();
    all.extend(map_topics());
    all.extend(debug_topics());
    all
}

/// One table row.
fn spec(
    name: &'static str,
    ros_type: &'static str,
    qos: QosKind,
    direction: Direction,
    meaning: &'static str,
) -> TopicSpec {
    TopicSpec {
        name,
        ros_type,
        qos,
        direction,
        meaning,
    }
}

/// What the node subscribes: images, calibration, GPS and TF.
fn input_topics() -> Vec<TopicSpec> {
    use Direction::In;
    vec![
        spec(
            "/{camera}/image_raw",
            Image::TYPE_NAME,
            QosKind::Sensor,
            In,
            "camera images (rgb8, bgr8, rgba8, bgra8, mono8), image_transport: raw",
        ),
        spec(
            "/{camera}/image_raw/compressed",
            CompressedImage::TYPE_NAME,
            QosKind::Sensor,
            In,
            "JPEG or PNG camera images, image_transport: compressed",
        ),
        spec(
            "/{camera}/camera_info",
            CameraInfo::TYPE_NAME,
            QosKind::Sensor,
            In,
            "intrinsics; the latest per camera is used",
        ),
        spec(
            "/gps/fix",
            NavSatFix::TYPE_NAME,
            QosKind::Sensor,
            In,
            "GPS fix for the OSM prior and the GPS-course heading",
        ),
        spec(
            TF_TOPIC,
            TFMessage::TYPE_NAME,
            QosKind::Tf,
            In,
            "dynamic transforms (heading frame → base_link)",
        ),
        spec(
            TF_STATIC_TOPIC,
            TFMessage::TYPE_NAME,
            QosKind::TfStatic,
            In,
            "static transforms (base_link → camera frames)",
        ),
    ]
}

/// The map the node publishes: the class grids, the elements and their markers.
fn map_topics() -> Vec<TopicSpec> {
    use Direction::Out;
    vec![
        spec(
            GRID_TOPICS[0].1,
            OccupancyGrid::TYPE_NAME,
            QosKind::Map,
            Out,
            "divider probability × 100, −1 where no camera sees",
        ),
        spec(
            GRID_TOPICS[1].1,
            OccupancyGrid::TYPE_NAME,
            QosKind::Map,
            Out,
            "ped_crossing probability × 100, −1 where no camera sees",
        ),
        spec(
            GRID_TOPICS[2].1,
            OccupancyGrid::TYPE_NAME,
            QosKind::Map,
            Out,
            "boundary probability × 100, −1 where no camera sees",
        ),
        spec(
            ELEMENTS_TOPIC,
            MapElementArray::TYPE_NAME,
            QosKind::Map,
            Out,
            "vectorized elements with stable ids, every frame (empty included)",
        ),
        spec(
            MARKERS_TOPIC,
            MarkerArray::TYPE_NAME,
            QosKind::Map,
            Out,
            "LINE_STRIP per element, ns = class, id = element id, DELETE for vanished ids",
        ),
    ]
}

/// The debug outputs, timing and diagnostics the node publishes.
fn debug_topics() -> Vec<TopicSpec> {
    use Direction::Out;
    vec![
        spec(
            IPM_TOPIC,
            Image::TYPE_NAME,
            QosKind::Map,
            Out,
            "the IPM image (rgb8, grid layout), publish.debug_ipm",
        ),
        spec(
            OSM_PRIOR_TOPIC,
            OccupancyGrid::TYPE_NAME,
            QosKind::Map,
            Out,
            "the OSM prior the network saw: 100 road, 0 not, −1 where a tile is missing \
             (or no fix/heading); publish.debug_osm_prior, with an OSM source",
        ),
        spec(
            TIMING_TOPIC,
            Timing::TYPE_NAME,
            QosKind::Map,
            Out,
            "per-stage time and latency of each frame",
        ),
        spec(
            DIAGNOSTICS_TOPIC,
            DiagnosticArray::TYPE_NAME,
            QosKind::Diagnostics,
            Out,
            "per camera rate/age/calibration, GPS, TF, OSM and each tile source, model; once a second",
        ),
    ]
}
