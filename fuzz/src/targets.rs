//! The fuzz targets' bodies: one function per parser, each taking the raw bytes an input
//! could hold. The nightly `cargo fuzz` targets call them, and on stable the workspace test
//! `tests/tests/fuzz_corpora.rs` replays the committed corpora through the same functions.
//!
//! A body never asserts on the outcome (any error is a fine answer to garbage); what counts as
//! a crash is a panic in the project's own code, one that escapes it, or running out of memory.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use genmapping::bag::{Bag, BagMetadata};
use genmapping::frontend::image::{decode_compressed, decode_image};
use genmapping::frontend::ingest::{ImageMsg, Ingest, WorkerStatus};
use genmapping::frontend::tf::TfBuffer;
use genmapping::geometry::{CameraModel, Rig};
use genmapping::model::{MapModel, NetworkConfig, infer::load_weights_bytes};
use genmapping::osm::tile_cache::DiskCache;
use genmapping::osm::{OsmMap, TileId};
use genmapping::params::ParamsFile;
use genmapping::params::node::NodeParams;
use genmapping::params::ros_args::parse_args;
use genmapping_msgs::cdr;
use genmapping_msgs::{
    builtin_interfaces, diagnostic_msgs, genmapping as gm, geometry_msgs, nav_msgs, sensor_msgs,
    std_msgs, tf2_msgs, visualization_msgs,
};

/// A target's body: the raw bytes of one input.
pub type Target = fn(&[u8]);

/// Every target, by the name of its `fuzz_targets/` file and corpus folder.
pub const TARGETS: &[(&str, Target)] = &[
    ("cdr", cdr_messages),
    ("image", image),
    ("camera_info", camera_info),
    ("tf", tf),
    ("ingest", ingest),
    ("mcap", mcap),
    ("db3", db3),
    ("bag_metadata", bag_metadata),
    ("pbf", pbf),
    ("osm_xml", osm_xml),
    ("tile_cache", tile_cache),
    ("params_file", params_file),
    ("ros_args", ros_args),
    ("rig", rig),
    ("network", network),
    ("weights", weights),
];

/// Whether a panic at `file` is in a dependency (the cargo registry or the standard library)
/// rather than in the project's own code: such a panic is input handled when the project's
/// guard around the dependency contains it, and a crash only when it escapes.
pub fn in_dependency(file: &str) -> bool {
    file.contains("/.cargo/registry/") || file.contains("/rustc/") || file.starts_with("library/")
}

/// Camera images are capped at this many pixels in the targets (the node's default cap).
const MAX_PIXELS: u64 = 8192 * 8192;

/// A scratch folder of this process for the parsers that read files.
fn scratch() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = std::env::temp_dir().join(format!("genmapping-fuzz-{}", std::process::id()));
        // A folder that cannot be made shows up as read errors in every target, not a panic.
        let _ = std::fs::create_dir_all(&d);
        d
    })
}

/// Writes `data` to `name` in the scratch folder and returns its path.
fn scratch_file(name: &str, data: &[u8]) -> PathBuf {
    let p = scratch().join(name);
    let _ = std::fs::write(&p, data);
    p
}

/// The `cdr` target's message types, by the index its first byte picks (fixture names of
/// `tests/fixtures/cdr/`, from which the seeds are made).
pub const CDR_TYPES: &[&str] = &[
    "builtin_interfaces__Time",
    "builtin_interfaces__Duration",
    "diagnostic_msgs__KeyValue",
    "diagnostic_msgs__DiagnosticStatus",
    "diagnostic_msgs__DiagnosticArray",
    "genmapping_msgs__MapElement",
    "genmapping_msgs__MapElementArray",
    "genmapping_msgs__Timing",
    "geometry_msgs__Point",
    "geometry_msgs__Point32",
    "geometry_msgs__Quaternion",
    "geometry_msgs__Pose",
    "geometry_msgs__TransformStamped",
    "nav_msgs__MapMetaData",
    "nav_msgs__OccupancyGrid",
    "sensor_msgs__RegionOfInterest",
    "sensor_msgs__CameraInfo",
    "sensor_msgs__Image",
    "sensor_msgs__CompressedImage",
    "sensor_msgs__NavSatFix",
    "std_msgs__Header",
    "tf2_msgs__TFMessage",
    "visualization_msgs__Marker",
    "visualization_msgs__MarkerArray",
];

/// Decodes `data` as one message type chosen by its first byte, and encodes it again.
pub fn cdr_messages(data: &[u8]) {
    fn roundtrip<T: serde::Serialize + serde::de::DeserializeOwned>(bytes: &[u8]) {
        if let Ok(m) = cdr::decode::<T>(bytes) {
            let _ = cdr::encode(&m);
        }
    }
    let Some((&which, bytes)) = data.split_first() else {
        return;
    };
    // Arms in the order of CDR_TYPES.
    match usize::from(which) % CDR_TYPES.len() {
        0 => roundtrip::<builtin_interfaces::Time>(bytes),
        1 => roundtrip::<builtin_interfaces::Duration>(bytes),
        2 => roundtrip::<diagnostic_msgs::KeyValue>(bytes),
        3 => roundtrip::<diagnostic_msgs::DiagnosticStatus>(bytes),
        4 => roundtrip::<diagnostic_msgs::DiagnosticArray>(bytes),
        5 => roundtrip::<gm::MapElement>(bytes),
        6 => roundtrip::<gm::MapElementArray>(bytes),
        7 => roundtrip::<gm::Timing>(bytes),
        8 => roundtrip::<geometry_msgs::Point>(bytes),
        9 => roundtrip::<geometry_msgs::Point32>(bytes),
        10 => roundtrip::<geometry_msgs::Quaternion>(bytes),
        11 => roundtrip::<geometry_msgs::Pose>(bytes),
        12 => roundtrip::<geometry_msgs::TransformStamped>(bytes),
        13 => roundtrip::<nav_msgs::MapMetaData>(bytes),
        14 => roundtrip::<nav_msgs::OccupancyGrid>(bytes),
        15 => roundtrip::<sensor_msgs::RegionOfInterest>(bytes),
        16 => roundtrip::<sensor_msgs::CameraInfo>(bytes),
        17 => roundtrip::<sensor_msgs::Image>(bytes),
        18 => roundtrip::<sensor_msgs::CompressedImage>(bytes),
        19 => roundtrip::<sensor_msgs::NavSatFix>(bytes),
        20 => roundtrip::<std_msgs::Header>(bytes),
        21 => roundtrip::<tf2_msgs::TFMessage>(bytes),
        22 => roundtrip::<visualization_msgs::Marker>(bytes),
        _ => roundtrip::<visualization_msgs::MarkerArray>(bytes),
    }
}

/// First byte 0: JPEG bytes, 1: PNG bytes (a `CompressedImage`); otherwise a CDR `Image`.
pub fn image(data: &[u8]) {
    let Some((&which, bytes)) = data.split_first() else {
        return;
    };
    match which {
        0 | 1 => {
            let msg = sensor_msgs::CompressedImage {
                format: if which == 0 { "jpeg" } else { "png" }.into(),
                data: bytes.to_vec(),
                ..Default::default()
            };
            let _ = decode_compressed(&msg, MAX_PIXELS);
        }
        _ => {
            if let Ok(msg) = cdr::decode::<sensor_msgs::Image>(bytes) {
                let _ = decode_image(&msg, MAX_PIXELS);
            }
        }
    }
}

/// A CDR `CameraInfo` turned into a camera model, which then projects and unprojects.
pub fn camera_info(data: &[u8]) {
    let Ok(info) = cdr::decode::<sensor_msgs::CameraInfo>(data) else {
        return;
    };
    for size in [None, Some((info.width / 2, info.height / 2)), Some((1, 1))] {
        if let Ok(cam) = CameraModel::from_camera_info("fuzz", &info, size) {
            for (u, v) in [(0.0, 0.0), (cam.width as f64 / 2.0, cam.height as f64)] {
                if let Some(ray) = cam.unproject(u, v) {
                    let _ = cam.project(&(ray * 10.0));
                }
            }
        }
    }
}

/// A CDR `TFMessage`, its transforms inserted (static by the first byte's low bit) into a
/// buffer that is then asked for every pair of frames it holds.
pub fn tf(data: &[u8]) {
    let Some((&which, bytes)) = data.split_first() else {
        return;
    };
    let Ok(msg) = cdr::decode::<tf2_msgs::TFMessage>(bytes) else {
        return;
    };
    let mut buf = TfBuffer::new(10_000_000_000);
    let mut frames = Vec::new();
    for (i, t) in msg.transforms.iter().enumerate() {
        let _ = buf.insert(t, (which >> (i % 8)) & 1 == 1);
        frames.push(t.header.frame_id.clone());
        frames.push(t.child_frame_id.clone());
    }
    frames.truncate(16);
    for a in &frames {
        for b in &frames {
            let _ = buf.lookup(a, b, 0);
            if let Some(t) = msg.transforms.first() {
                let stamp =
                    t.header.stamp.sec as i64 * 1_000_000_000 + t.header.stamp.nanosec as i64;
                let _ = buf.lookup(a, b, stamp);
            }
        }
    }
}

/// A stream of node inputs: records of `[kind][len: u16 LE][CDR bytes]`, kind 0–3 a camera's
/// `camera_info`, 4–7 its compressed image, 8–11 its raw image, 12 `/tf`, 13 `/tf_static`,
/// 14 a GPS fix; fed to the node's ingest state as the subscriptions would.
pub fn ingest(data: &[u8]) {
    let mut params = NodeParams::default();
    params.cameras.truncate(4);
    let topics = params
        .cameras
        .iter()
        .map(|c| (params.image_topic(c), params.camera_info_topic(c)))
        .collect();
    let mut ingest = Ingest::new(&params, topics);
    let t0 = Instant::now();
    let mut rest = data;
    let mut step = 0u64;
    while rest.len() >= 3 {
        let kind = rest[0];
        let len = (u16::from_le_bytes([rest[1], rest[2]]) as usize).min(rest.len() - 3);
        let (msg, tail) = rest[3..].split_at(len);
        rest = tail;
        step += 1;
        // Each record is 50 ms later, so sync, hold and staleness deadlines pass too.
        let now = t0 + Duration::from_millis(50 * step);
        let cam = (kind % 4) as usize;
        match kind % 16 {
            0..=3 => {
                if let Ok(info) = cdr::decode::<sensor_msgs::CameraInfo>(msg) {
                    let _ = ingest.camera_info(cam, &info, now);
                }
            }
            4..=7 => {
                if let Ok(img) = cdr::decode::<sensor_msgs::CompressedImage>(msg) {
                    let _ = ingest.image_msg(cam, ImageMsg::Compressed(&img), now);
                }
            }
            8..=11 => {
                if let Ok(img) = cdr::decode::<sensor_msgs::Image>(msg) {
                    let _ = ingest.image_msg(cam, ImageMsg::Raw(&img), now);
                }
            }
            12 | 13 => {
                if let Ok(tf) = cdr::decode::<tf2_msgs::TFMessage>(msg) {
                    let _ = ingest.tf(&tf, kind % 16 == 13);
                    let _ = ingest.poll(now);
                }
            }
            _ => {
                if let Ok(fix) = cdr::decode::<sensor_msgs::NavSatFix>(msg) {
                    ingest.fix(&fix, now);
                    let _ = ingest.poll(now);
                    let _ = ingest.latest_pose();
                }
            }
        }
    }
    let _ = ingest.flush();
    let _ = ingest.diagnostics(
        "/genmapping",
        builtin_interfaces::Time::default(),
        t0 + Duration::from_millis(50 * step + 50),
        &WorkerStatus::default(),
    );
}

/// Opens a bag file and reads every message, decoding the node's input types.
fn read_bag(path: &Path) {
    let Ok(bag) = Bag::open(path) else { return };
    let _ = (bag.message_count(), bag.duration_ns(), bag.topics().len());
    for m in bag.messages() {
        let Ok(m) = m else { break };
        match m.topic.rsplit('/').next() {
            Some("camera_info") => drop(m.decode::<sensor_msgs::CameraInfo>()),
            Some("compressed") => drop(m.decode::<sensor_msgs::CompressedImage>()),
            Some("tf" | "tf_static") => drop(m.decode::<tf2_msgs::TFMessage>()),
            Some("fix") => drop(m.decode::<sensor_msgs::NavSatFix>()),
            _ => drop(m.decode::<sensor_msgs::Image>()),
        }
    }
}

/// An MCAP file, read to its end.
pub fn mcap(data: &[u8]) {
    read_bag(&scratch_file("input.mcap", data));
}

/// A sqlite3 (`.db3`) bag file, read to its end.
pub fn db3(data: &[u8]) {
    read_bag(&scratch_file("input.db3", data));
}

/// A bag folder whose `metadata.yaml` is `data`, beside one small valid MCAP file.
pub fn bag_metadata(data: &[u8]) {
    let _ = std::str::from_utf8(data).map(BagMetadata::parse);
    let dir = scratch().join("bag");
    let _ = std::fs::create_dir_all(&dir);
    let _ = std::fs::write(dir.join("metadata.yaml"), data);
    read_bag(&dir);
}

/// An OpenStreetMap PBF extract, loaded as the node loads `osm.map_file`.
pub fn pbf(data: &[u8]) {
    load_osm(&scratch_file("input.osm.pbf", data));
}

/// An OpenStreetMap XML extract (or Overpass answer, or tile), loaded likewise.
pub fn osm_xml(data: &[u8]) {
    load_osm(&scratch_file("input.osm", data));
}

fn load_osm(path: &Path) {
    let highways: Vec<String> = ["primary", "secondary", "residential", "service"]
        .map(String::from)
        .into();
    if let Ok(map) = OsmMap::load(path, &highways)
        && let Some(w) = map.ways().first()
        && let Some(p) = w.coords.first()
    {
        let _ = map.ways_near(*p, 60.0);
    }
}

/// A tile cache entry: the file the cache would hold for one tile, read back through it.
pub fn tile_cache(data: &[u8]) {
    let cache = DiskCache::new(scratch().join("cache"), 1 << 20);
    let Some(tile) = TileId::new(16, 37_300, 18_950) else {
        return;
    };
    let path = cache.path_of(tile);
    if let Some(parent) = path.parent() {
        let _ = std::fs::create_dir_all(parent);
    }
    let _ = std::fs::write(&path, data);
    let _ = cache.get(tile);
    let _ = cache.entries();
    let _ = cache.total_bytes();
}

/// A ROS 2 params file, then the node's configuration from what it gives `/genmapping`.
pub fn params_file(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(file) = ParamsFile::parse(text, "fuzz.yaml") {
        for fqn in ["/genmapping", "/ns/genmapping", "/x"] {
            let values = file.values_for(fqn);
            let _ = NodeParams::from_values(&values).map(|p| p.grid.bev_grid());
        }
    }
}

/// A command line (arguments separated by NUL bytes), then the node's identity, names and
/// parameters from it.
pub fn ros_args(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let argv = std::iter::once("genmapping_node").chain(text.split('\0'));
    let Ok(parsed) = parse_args(argv) else { return };
    if let Ok(node) = parsed.ros.identity("genmapping", "/") {
        let _ = parsed
            .ros
            .resolver(&node)
            .map(|r| r.resolve("~/map/divider"));
        // Params files named on the line are not read: the fuzzer must not open paths.
        if parsed.ros.params_files.is_empty() {
            let _ = parsed.ros.node_params(&node);
        }
    }
}

/// A rig YAML file.
pub fn rig(data: &[u8]) {
    if let Ok(text) = std::str::from_utf8(data)
        && let Ok(rig) = Rig::from_yaml(text)
    {
        let _ = rig.to_yaml();
        let sizes: Vec<(u32, u32)> = rig.cameras.iter().map(|_| (320, 180)).collect();
        let _ = rig.resized(&sizes);
    }
}

/// A network configuration YAML file (checked, not built: building allocates the weights).
pub fn network(data: &[u8]) {
    if let Ok(text) = std::str::from_utf8(data)
        && let Ok(config) = NetworkConfig::parse(text, "fuzz.yaml")
    {
        let _ = config.deep_channels();
    }
}

/// A weights (burnpack) file, loaded into the `lite` network.
pub fn weights(data: &[u8]) {
    static NET: OnceLock<Option<MapModel>> = OnceLock::new();
    let model = NET.get_or_init(|| NetworkConfig::named("lite").ok().map(MapModel::untrained));
    if let Some(model) = model {
        let _ = load_weights_bytes(model.network().clone(), data, "fuzz.bpk");
    }
}
