//! The node's typed configuration, built from and turned back into flat ROS 2 parameters.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::path::PathBuf;
use std::time::Duration;

use thiserror::Error;

use super::names::{NameProblem, validate_topic_name};
use super::value::{ParamType, ParamValue};
use crate::grid::{BevGrid, GridError};

/// The node's default name.
pub const NODE_NAME: &str = "genmapping_node";

/// The `{camera}` placeholder in topic patterns.
pub const CAMERA_PLACEHOLDER: &str = "{camera}";

/// The nuScenes rig's cameras, the default for `cameras`.
pub const DEFAULT_CAMERAS: [&str; 6] = [
    "cam_front_left",
    "cam_front",
    "cam_front_right",
    "cam_back_left",
    "cam_back",
    "cam_back_right",
];

/// OSM `highway` values whose centrelines form the prior (docs/DESIGN.md, BEV grid), the default
/// for `osm.highways`.
pub use crate::osm::DEFAULT_HIGHWAYS;

/// Largest OSM line thickness accepted, in cells; beyond it the prior is a blob, not a road.
pub const MAX_THICKNESS_CELLS: i64 = 50;

/// Tile zoom levels accepted for `osm.zoom`: below 12 one Overpass answer covers a city
/// (~10 km a side), above 17 a grid needs dozens of tiles (~300 m a side).
pub const OSM_ZOOMS: std::ops::RangeInclusive<i64> = 12..=17;

/// Largest `limits.max_image_pixels` accepted (16384 × 16384).
pub const MAX_IMAGE_PIXELS_LIMIT: i64 = 16384 * 16384;

/// Longest `osm.timeout` accepted, seconds.
pub const MAX_OSM_TIMEOUT_S: f64 = 600.0;

/// Longest `osm.prefetch_ahead` accepted, metres.
pub const MAX_PREFETCH_AHEAD_M: f64 = 5000.0;

/// Default `ipm.decode_pixels_per_cell`: the default weights were trained on the nuScenes rig
/// at 800×450, 1.8–2.8 px per cell at the default grid's far corner, and a coarser decode
/// blurs the lane paint the IPM image shows them (README "Node").
pub const DEFAULT_DECODE_PIXELS_PER_CELL: f64 = 2.0;

/// How camera images arrive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ImageTransport {
    /// `sensor_msgs/Image` on the image topic.
    #[default]
    Raw,
    /// `sensor_msgs/CompressedImage` on the image topic + `/compressed`.
    Compressed,
}

impl ImageTransport {
    /// The parameter spelling, `raw` or `compressed`.
    pub fn as_str(self) -> &'static str {
        match self {
            ImageTransport::Raw => "raw",
            ImageTransport::Compressed => "compressed",
        }
    }

    /// The inverse of [`ImageTransport::as_str`].
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "raw" => Some(ImageTransport::Raw),
            "compressed" => Some(ImageTransport::Compressed),
            _ => None,
        }
    }
}

/// Which network configuration to build (docs/DESIGN.md, Network).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ModelConfig {
    /// Sized for real time on a CPU; its weights are embedded.
    #[default]
    Lite,
    /// The paper's widths.
    Paper,
}

impl ModelConfig {
    /// The parameter spelling, `lite` or `paper`.
    pub fn as_str(self) -> &'static str {
        match self {
            ModelConfig::Lite => "lite",
            ModelConfig::Paper => "paper",
        }
    }

    /// The inverse of [`ModelConfig::as_str`].
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "lite" => Some(ModelConfig::Lite),
            "paper" => Some(ModelConfig::Paper),
            _ => None,
        }
    }
}

/// Topic patterns (`topics.*`).
#[derive(Debug, Clone, PartialEq)]
pub struct TopicParams {
    /// Image topic pattern, `{camera}` substituted; `/compressed` is appended for that transport.
    pub image: String,
    /// `camera_info` topic pattern, `{camera}` substituted.
    pub camera_info: String,
    /// `sensor_msgs/NavSatFix` topic.
    pub gps: String,
}

/// Frame ids (`frames.*`).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameParams {
    /// The vehicle frame the maps are published in.
    pub base_link: String,
    /// The ENU frame whose yaw to `base_link` is the heading.
    pub heading: String,
}

/// BEV grid (`grid.*`).
#[derive(Debug, Clone, PartialEq)]
pub struct GridParams {
    /// `[min, max)` along x in metres.
    pub range_x: [f64; 2],
    /// `[min, max)` along y in metres.
    pub range_y: [f64; 2],
    /// Cell size in metres.
    pub resolution: f64,
}

impl GridParams {
    /// The grid these parameters describe.
    pub fn bev_grid(&self) -> Result<BevGrid, GridError> {
        BevGrid::new(self.range_x, self.range_y, self.resolution)
    }
}

/// IPM (`ipm.*`).
#[derive(Debug, Clone, PartialEq)]
pub struct IpmParams {
    /// Height of the ground plane in `base_link`, metres.
    pub plane_height: f64,
    /// Image pixels per grid cell a JPEG's reduced decode keeps at the grid's far corner.
    pub decode_pixels_per_cell: f64,
}

/// OSM prior (`osm.*`).
#[derive(Debug, Clone, PartialEq)]
pub struct OsmParams {
    /// Extract to draw the prior from; `None` (parameter `""`): none.
    pub map_file: Option<PathBuf>,
    /// Slippy tile folder (`<dir>/<z>/<x>/<y>.osm[.pbf]`); `None` (parameter `""`): off.
    pub tiles_dir: Option<PathBuf>,
    /// Overpass API endpoint for tiles no local source has; `None` (parameter `""`): off.
    pub overpass_url: Option<String>,
    /// Allow plain http to a non-loopback `overpass_url`.
    pub allow_http: bool,
    /// Tile cache folder; `None` (parameter `""`): `$XDG_CACHE_HOME/genmapping`.
    pub cache_dir: Option<PathBuf>,
    /// Zoom level of the tiles.
    pub zoom: u8,
    /// Limit of one tile request, seconds.
    pub timeout: f64,
    /// Tiles this far ahead of the car are fetched before it gets there, metres.
    pub prefetch_ahead: f64,
    /// `highway` values drawn.
    pub highways: Vec<String>,
    /// Line thickness in cells.
    pub thickness_cells: u32,
}

/// Heading from GPS (`heading.*`).
#[derive(Debug, Clone, PartialEq)]
pub struct HeadingParams {
    /// Distance between fixes before their course is trusted as the heading, metres.
    pub min_course_distance: f64,
}

/// Camera synchronisation (`sync.*`).
#[derive(Debug, Clone, PartialEq)]
pub struct SyncParams {
    /// Largest stamp difference within one synced set, seconds.
    pub slop: f64,
    /// A camera silent this long is dropped from the set, seconds.
    pub camera_timeout: f64,
}

impl SyncParams {
    /// `slop` as a duration.
    pub fn slop_duration(&self) -> Duration {
        seconds(self.slop)
    }

    /// `camera_timeout` as a duration.
    pub fn camera_timeout_duration(&self) -> Duration {
        seconds(self.camera_timeout)
    }
}

/// Seconds as a duration without the panic of `Duration::from_secs_f64`: the fields are public,
/// so a value built in code may be negative, NaN or huge (clamped to zero or `Duration::MAX`).
fn seconds(s: f64) -> Duration {
    Duration::try_from_secs_f64(s).unwrap_or(if s > 0.0 {
        Duration::MAX
    } else {
        Duration::ZERO
    })
}

/// Network (`model.*`).
#[derive(Debug, Clone, PartialEq)]
pub struct ModelParams {
    /// Network configuration.
    pub config: ModelConfig,
    /// Weights file; `None` (parameter `""`): the embedded default.
    pub weights: Option<PathBuf>,
}

/// Optional outputs (`publish.*`).
#[derive(Debug, Clone, PartialEq)]
pub struct PublishParams {
    /// Publish `~/debug/ipm`.
    pub debug_ipm: bool,
    /// Publish `~/debug/osm_prior` (with an OSM source).
    pub debug_osm_prior: bool,
}

impl OsmParams {
    /// Whether any source of the prior is configured.
    pub fn has_source(&self) -> bool {
        self.map_file.is_some() || self.uses_tiles()
    }

    /// Whether the prior comes from tiles (a tile folder, a cache set by name, or Overpass)
    /// rather than from one extract alone.
    pub fn uses_tiles(&self) -> bool {
        self.tiles_dir.is_some() || self.overpass_url.is_some() || self.cache_dir.is_some()
    }
}

/// Input limits (`limits.*`).
#[derive(Debug, Clone, PartialEq)]
pub struct LimitParams {
    /// Most pixels a camera image may declare; larger ones are refused from the header.
    pub max_image_pixels: u64,
}

/// DDS participant (`dds.*`).
#[derive(Debug, Clone, PartialEq)]
pub struct DdsParams {
    /// Network interfaces to bind; empty: all.
    pub interfaces: Vec<String>,
}

/// Every parameter of the node, typed and validated.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeParams {
    /// Camera names, substituted for `{camera}` in the topic patterns.
    pub cameras: Vec<String>,
    /// Raw or compressed images.
    pub image_transport: ImageTransport,
    /// Topic patterns.
    pub topics: TopicParams,
    /// Frame ids.
    pub frames: FrameParams,
    /// Rig YAML used for cameras TF has no transform for; `None` (parameter `""`): none.
    pub rig_file: Option<PathBuf>,
    /// BEV grid.
    pub grid: GridParams,
    /// IPM.
    pub ipm: IpmParams,
    /// OSM prior.
    pub osm: OsmParams,
    /// GPS heading.
    pub heading: HeadingParams,
    /// Synchronisation.
    pub sync: SyncParams,
    /// Network.
    pub model: ModelParams,
    /// Optional outputs.
    pub publish: PublishParams,
    /// Input limits.
    pub limits: LimitParams,
    /// DDS.
    pub dds: DdsParams,
    /// Use `/clock` (handled by ros2-client; accepted so params files may set it).
    pub use_sim_time: bool,
}

impl Default for NodeParams {
    /// The nuScenes rig on raw topics, the paper's grid, the embedded `lite` weights.
    fn default() -> Self {
        Self {
            cameras: DEFAULT_CAMERAS.iter().map(|s| s.to_string()).collect(),
            image_transport: ImageTransport::Raw,
            topics: TopicParams {
                image: "/{camera}/image_raw".into(),
                camera_info: "/{camera}/camera_info".into(),
                gps: "/gps/fix".into(),
            },
            frames: FrameParams {
                base_link: "base_link".into(),
                heading: "map".into(),
            },
            rig_file: None,
            grid: GridParams {
                range_x: [-30.0, 30.0],
                range_y: [-15.0, 15.0],
                resolution: 0.15,
            },
            ipm: IpmParams {
                plane_height: 0.0,
                decode_pixels_per_cell: DEFAULT_DECODE_PIXELS_PER_CELL,
            },
            osm: OsmParams {
                map_file: None,
                tiles_dir: None,
                overpass_url: None,
                allow_http: false,
                cache_dir: None,
                zoom: crate::osm::tiles::DEFAULT_ZOOM,
                timeout: 30.0,
                prefetch_ahead: 300.0,
                highways: DEFAULT_HIGHWAYS.iter().map(|s| s.to_string()).collect(),
                thickness_cells: 5,
            },
            heading: HeadingParams {
                min_course_distance: 2.0,
            },
            sync: SyncParams {
                slop: 0.1,
                camera_timeout: 3.0,
            },
            model: ModelParams {
                config: ModelConfig::Lite,
                weights: None,
            },
            publish: PublishParams {
                debug_ipm: true,
                debug_osm_prior: true,
            },
            limits: LimitParams {
                max_image_pixels: crate::frontend::image::MAX_IMAGE_PIXELS,
            },
            dds: DdsParams {
                interfaces: Vec::new(),
            },
            use_sim_time: false,
        }
    }
}

/// One bad parameter.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParamError {
    /// The value has the wrong type.
    #[error("parameter `{key}`: expected {expected}, got {found} `{value}`")]
    TypeMismatch {
        /// Parameter name.
        key: String,
        /// Type the node declares.
        expected: ParamType,
        /// Type given.
        found: ParamType,
        /// Value given, YAML form.
        value: String,
    },
    /// No such parameter (a typo, usually).
    #[error("unknown parameter `{key}`{}", .suggestion.as_ref().map(|s| format!(" (did you mean `{s}`?)")).unwrap_or_default())]
    Unknown {
        /// Parameter name given.
        key: String,
        /// The nearest real parameter name, if one is close.
        suggestion: Option<String>,
    },
    /// Right type, bad value.
    #[error("parameter `{key}` = {value}: {reason}")]
    Invalid {
        /// Parameter name.
        key: String,
        /// Value given, YAML form.
        value: String,
        /// Why it is rejected.
        reason: String,
    },
}

impl ParamError {
    /// The parameter this error is about.
    pub fn key(&self) -> &str {
        match self {
            ParamError::TypeMismatch { key, .. }
            | ParamError::Unknown { key, .. }
            | ParamError::Invalid { key, .. } => key,
        }
    }
}

/// Every problem found in a set of parameters (never empty).
#[derive(Debug, Clone, PartialEq, Error)]
pub struct ConfigError {
    /// The problems, in parameter order.
    pub errors: Vec<ParamError>,
}

impl ConfigError {
    /// The error for `key`, if there is one.
    pub fn for_key(&self, key: &str) -> Option<&ParamError> {
        self.errors.iter().find(|e| e.key() == key)
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.errors.as_slice() {
            [one] => write!(f, "{one}"),
            many => {
                write!(f, "{} invalid parameters:", many.len())?;
                for e in many {
                    write!(f, "\n  - {e}")?;
                }
                Ok(())
            }
        }
    }
}

/// A parameter as the node declares it: for `NodeOptions::declare_parameter` and the README.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamDescriptor {
    /// Dotted name.
    pub name: &'static str,
    /// Declared type.
    pub ty: ParamType,
    /// Default value (`NodeParams::default()`).
    pub default: ParamValue,
    /// One-line meaning.
    pub description: &'static str,
    /// Accepted values, for `ParameterDescriptor.additional_constraints`.
    pub constraints: &'static str,
}

/// `(name, type, description, constraints)` of every parameter, in file order.
const TABLE: &[(&str, ParamType, &str, &str)] = &[
    (
        "cameras",
        ParamType::StringArray,
        "Camera names, substituted for {camera} in the topic patterns",
        "non-empty, distinct, each a relative ROS name",
    ),
    (
        "image_transport",
        ParamType::String,
        "How images arrive: raw (sensor_msgs/Image) or compressed (CompressedImage on the image topic + /compressed)",
        "raw or compressed",
    ),
    (
        "topics.image",
        ParamType::String,
        "Image topic pattern per camera",
        "valid ROS name once {camera} is substituted; must contain {camera} with several cameras",
    ),
    (
        "topics.camera_info",
        ParamType::String,
        "camera_info topic pattern per camera (the latest message is used)",
        "valid ROS name once {camera} is substituted; must contain {camera} with several cameras",
    ),
    (
        "topics.gps",
        ParamType::String,
        "sensor_msgs/NavSatFix topic",
        "valid ROS name, no {camera}",
    ),
    (
        "frames.base_link",
        ParamType::String,
        "Vehicle frame; maps are published in it",
        "non-empty frame id, no leading '/', no whitespace",
    ),
    (
        "frames.heading",
        ParamType::String,
        "ENU frame whose yaw to base_link is the heading (else GPS course)",
        "non-empty frame id, no leading '/', no whitespace, not base_link",
    ),
    (
        "rig_file",
        ParamType::String,
        "Rig YAML with fallback extrinsics for cameras TF has no transform for (\"\" = none)",
        "path or \"\"",
    ),
    (
        "grid.range_x",
        ParamType::DoubleArray,
        "BEV grid extent along x [min, max) in metres",
        "two finite numbers, min < max, at most 4096 cells",
    ),
    (
        "grid.range_y",
        ParamType::DoubleArray,
        "BEV grid extent along y [min, max) in metres",
        "two finite numbers, min < max, at most 4096 cells",
    ),
    (
        "grid.resolution",
        ParamType::Double,
        "BEV cell size in metres",
        "finite, > 0",
    ),
    (
        "ipm.plane_height",
        ParamType::Double,
        "Height of the IPM ground plane in base_link, metres",
        "finite",
    ),
    (
        "ipm.decode_pixels_per_cell",
        ParamType::Double,
        "Image pixels per grid cell that JPEG decoding keeps at the grid's far corner (JPEGs decode at the smallest DCT scale that keeps them)",
        "finite, >= 0.125, at most 64",
    ),
    (
        "osm.map_file",
        ParamType::String,
        "OpenStreetMap extract (.osm.pbf or .osm) for the prior, asked first (\"\" = none)",
        "path or \"\"",
    ),
    (
        "osm.tiles_dir",
        ParamType::String,
        "Slippy tile folder <z>/<x>/<y>.osm[.pbf] (genmapping osm-tiles), asked after the extract (\"\" = off)",
        "path or \"\"",
    ),
    (
        "osm.overpass_url",
        ParamType::String,
        "Overpass API endpoint for tiles no local source has, cached on disk (\"\" = off)",
        "\"\", https://…, or http:// to a loopback host (any host with osm.allow_http)",
    ),
    (
        "osm.allow_http",
        ParamType::Bool,
        "Allow plain http to a non-loopback osm.overpass_url (a depot server)",
        "",
    ),
    (
        "osm.cache_dir",
        ParamType::String,
        "Tile cache folder (\"\" = $XDG_CACHE_HOME/genmapping, else ~/.cache/genmapping)",
        "path or \"\"",
    ),
    (
        "osm.zoom",
        ParamType::Integer,
        "Zoom level of the slippy tiles",
        "12 to 17",
    ),
    (
        "osm.timeout",
        ParamType::Double,
        "Limit of one Overpass request, seconds",
        "finite, > 0, at most 600",
    ),
    (
        "osm.prefetch_ahead",
        ParamType::Double,
        "Tiles this far ahead along the heading are fetched before the car gets there, metres",
        "finite, >= 0, at most 5000",
    ),
    (
        "osm.highways",
        ParamType::StringArray,
        "OSM highway=* values drawn into the prior",
        "non-empty, distinct, no whitespace",
    ),
    (
        "osm.thickness_cells",
        ParamType::Integer,
        "Prior line thickness in grid cells",
        "1 to 50",
    ),
    (
        "heading.min_course_distance",
        ParamType::Double,
        "Distance between GPS fixes before their course is used as heading, metres",
        "finite, > 0",
    ),
    (
        "sync.slop",
        ParamType::Double,
        "Largest stamp spread within one synced camera set, seconds",
        "finite, >= 0",
    ),
    (
        "sync.camera_timeout",
        ParamType::Double,
        "A camera silent this long is left out of the set, seconds",
        "finite, > 0",
    ),
    (
        "model.config",
        ParamType::String,
        "Network configuration",
        "lite or paper",
    ),
    (
        "model.weights",
        ParamType::String,
        "Weights file (.bpk) (\"\" = the embedded default)",
        "path or \"\"",
    ),
    (
        "publish.debug_ipm",
        ParamType::Bool,
        "Publish the IPM image on ~/debug/ipm",
        "",
    ),
    (
        "publish.debug_osm_prior",
        ParamType::Bool,
        "Publish the rasterized OSM prior on ~/debug/osm_prior (with an OSM source)",
        "",
    ),
    (
        "limits.max_image_pixels",
        ParamType::Integer,
        "Most pixels a camera image may declare; larger ones are refused from their header, before decoding",
        "1 to 268435456 (16384²)",
    ),
    (
        "dds.interfaces",
        ParamType::StringArray,
        "Network interfaces the DDS participant binds ([] = all; tests use [lo])",
        "distinct interface names",
    ),
    (
        "use_sim_time",
        ParamType::Bool,
        "Follow /clock (handled by ros2-client)",
        "",
    ),
];

/// Keys ROS tools set on every node that we accept and ignore (`qos_overrides.*` by prefix).
const IGNORED_KEYS: &[&str] = &["start_type_description_service"];
const IGNORED_PREFIX: &str = "qos_overrides.";

/// Whether `key` is a ROS-wide key the node accepts and ignores.
pub fn is_ignored_key(key: &str) -> bool {
    IGNORED_KEYS.contains(&key) || key.starts_with(IGNORED_PREFIX)
}

/// Edit distance, for "did you mean" on unknown keys.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

fn suggest(key: &str) -> Option<String> {
    let last = key.rsplit('.').next().unwrap_or(key);
    TABLE
        .iter()
        .map(|(name, ..)| (edit_distance(key, name), *name))
        .filter(|(d, name)| *d <= 3 || name.rsplit('.').next() == Some(last))
        .min()
        .map(|(_, name)| name.to_string())
}

/// Reads typed values out of the flat map, collecting errors instead of stopping at the first.
struct Reader<'a> {
    values: &'a BTreeMap<String, ParamValue>,
    errors: Vec<ParamError>,
}

impl Reader<'_> {
    fn mismatch(&mut self, key: &str, expected: ParamType, v: &ParamValue) {
        self.errors.push(ParamError::TypeMismatch {
            key: key.to_string(),
            expected,
            found: v.param_type(),
            value: v.to_string(),
        });
    }

    fn invalid(&mut self, key: &str, value: impl fmt::Display, reason: impl Into<String>) {
        self.errors.push(ParamError::Invalid {
            key: key.to_string(),
            value: value.to_string(),
            reason: reason.into(),
        });
    }

    /// `Some(value)` if `key` is set with the right type; `None` if unset or mistyped (error
    /// recorded), so callers fall back to the default and skip value checks.
    fn bool(&mut self, key: &str) -> Option<bool> {
        match self.values.get(key)? {
            ParamValue::Bool(b) => Some(*b),
            v => {
                self.mismatch(key, ParamType::Bool, v);
                None
            }
        }
    }

    fn int(&mut self, key: &str) -> Option<i64> {
        match self.values.get(key)? {
            ParamValue::Integer(i) => Some(*i),
            v => {
                self.mismatch(key, ParamType::Integer, v);
                None
            }
        }
    }

    /// Integers are accepted for doubles: ROS users write `0` for `0.0`.
    fn double(&mut self, key: &str) -> Option<f64> {
        match self.values.get(key)? {
            ParamValue::Double(x) => Some(*x),
            ParamValue::Integer(i) => Some(*i as f64),
            v => {
                self.mismatch(key, ParamType::Double, v);
                None
            }
        }
    }

    fn string(&mut self, key: &str) -> Option<String> {
        match self.values.get(key)? {
            ParamValue::String(s) => Some(s.clone()),
            v => {
                self.mismatch(key, ParamType::String, v);
                None
            }
        }
    }

    fn strings(&mut self, key: &str) -> Option<Vec<String>> {
        match self.values.get(key)? {
            ParamValue::StringArray(v) => Some(v.clone()),
            // `[]` has no element type in YAML; an empty array of any type is an empty list.
            v if v.is_empty_array() => Some(Vec::new()),
            v => {
                self.mismatch(key, ParamType::StringArray, v);
                None
            }
        }
    }

    fn doubles(&mut self, key: &str) -> Option<Vec<f64>> {
        match self.values.get(key)? {
            ParamValue::DoubleArray(v) => Some(v.clone()),
            ParamValue::IntegerArray(v) => Some(v.iter().map(|i| *i as f64).collect()),
            v if v.is_empty_array() => Some(Vec::new()),
            v => {
                self.mismatch(key, ParamType::DoubleArray, v);
                None
            }
        }
    }

    fn path(&mut self, key: &str, default: &Option<PathBuf>) -> Option<PathBuf> {
        match self.string(key) {
            Some(s) if s.is_empty() => None,
            Some(s) => Some(PathBuf::from(s)),
            None => default.clone(),
        }
    }

    /// A list of distinct, non-empty, whitespace-free names.
    fn names(&mut self, key: &str, default: &[String], allow_empty: bool) -> Vec<String> {
        let Some(list) = self.strings(key) else {
            return default.to_vec();
        };
        let shown = ParamValue::StringArray(list.clone());
        if list.is_empty() && !allow_empty {
            self.invalid(key, &shown, "the list is empty");
            return default.to_vec();
        }
        let mut seen = BTreeSet::new();
        for name in &list {
            if name.is_empty() || name.chars().any(char::is_whitespace) {
                self.invalid(
                    key,
                    &shown,
                    format!("{name:?} is empty or contains whitespace"),
                );
                return default.to_vec();
            }
            if !seen.insert(name) {
                self.invalid(key, &shown, format!("{name:?} appears more than once"));
                return default.to_vec();
            }
        }
        list
    }

    fn frame(&mut self, key: &str, default: &str) -> String {
        let Some(frame) = self.string(key) else {
            return default.to_string();
        };
        // tf2 rejects a leading slash; whitespace is never meant.
        let reason = if frame.is_empty() {
            Some("a frame id cannot be empty")
        } else if frame.starts_with('/') {
            Some("tf2 frame ids have no leading '/'")
        } else if frame.chars().any(|c| c.is_whitespace() || c.is_control()) {
            Some("a frame id cannot contain whitespace")
        } else {
            None
        };
        match reason {
            Some(r) => {
                self.invalid(key, ParamValue::String(frame), r);
                default.to_string()
            }
            None => frame,
        }
    }

    fn range(&mut self, key: &str) -> Option<[f64; 2]> {
        let v = self.doubles(key)?;
        let shown = ParamValue::DoubleArray(v.clone());
        match v.as_slice() {
            [min, max] if !(min.is_finite() && max.is_finite()) => {
                self.invalid(key, shown, "both bounds must be finite");
            }
            [min, max] if min >= max => {
                self.invalid(
                    key,
                    shown,
                    "the range must be increasing, [min, max) with min < max",
                );
            }
            [min, max] => return Some([*min, *max]),
            _ => self.invalid(
                key,
                shown,
                format!("expected [min, max], got {} numbers", v.len()),
            ),
        }
        None
    }

    /// A finite double passing `ok`, else the default with an error giving `reason`.
    fn checked_double(
        &mut self,
        key: &str,
        default: f64,
        ok: impl Fn(f64) -> bool,
        reason: &str,
    ) -> f64 {
        match self.double(key) {
            Some(x) if x.is_finite() && ok(x) => x,
            Some(x) => {
                self.invalid(key, ParamValue::Double(x), reason);
                default
            }
            None => default,
        }
    }

    /// A topic pattern: `{camera}` substituted for every camera must give a valid ROS name.
    fn pattern(&mut self, key: &str, default: &str, cameras: &[String], suffix: &str) -> String {
        let Some(pattern) = self.string(key) else {
            return default.to_string();
        };
        let shown = ParamValue::String(pattern.clone());
        if cameras.len() > 1 && !pattern.contains(CAMERA_PLACEHOLDER) {
            self.invalid(
                key,
                shown,
                format!("must contain {CAMERA_PLACEHOLDER}: otherwise all cameras share one topic"),
            );
            return default.to_string();
        }
        for camera in cameras {
            let topic = format!("{}{suffix}", pattern.replace(CAMERA_PLACEHOLDER, camera));
            if let Err(e) = validate_topic_name(&topic) {
                let reason = if matches!(e.problem, NameProblem::BadChar('{' | '}')) {
                    format!("only {CAMERA_PLACEHOLDER} may be substituted ({e})")
                } else {
                    format!("for camera {camera:?}: {e}")
                };
                self.invalid(key, shown, reason);
                return default.to_string();
            }
        }
        pattern
    }
}

/// One reader per section of the config, each reporting its problems into `errors`.
impl Reader<'_> {
    /// Reports every key that is neither in the table nor set by ROS tools.
    fn unknown_keys(&mut self) {
        for key in self.values.keys() {
            if !TABLE.iter().any(|(name, ..)| name == key) && !is_ignored_key(key) {
                self.errors.push(ParamError::Unknown {
                    key: key.clone(),
                    suggestion: suggest(key),
                });
            }
        }
    }

    /// The camera names, each usable as a relative topic name.
    fn cameras(&mut self, d: &NodeParams) -> Vec<String> {
        let cameras = self.names("cameras", &d.cameras, false);
        for camera in &cameras {
            // A camera name becomes part of topic names, so it must be a relative name itself.
            let bad = if camera.starts_with(['/', '~']) {
                Some("must be relative (no leading '/' or '~')".to_string())
            } else {
                validate_topic_name(camera)
                    .err()
                    .map(|e| e.problem.to_string())
            };
            if let Some(reason) = bad {
                self.invalid(
                    "cameras",
                    ParamValue::StringArray(cameras.clone()),
                    format!("camera {camera:?}: {reason}"),
                );
                break;
            }
        }

        cameras
    }

    /// The image transport (raw or compressed).
    fn image_transport(&mut self, d: &NodeParams) -> ImageTransport {
        match self.string("image_transport") {
            Some(s) => ImageTransport::parse(&s).unwrap_or_else(|| {
                self.invalid(
                    "image_transport",
                    ParamValue::String(s),
                    "unknown transport; expected raw or compressed",
                );
                d.image_transport
            }),
            None => d.image_transport,
        }
    }

    /// The topic names; the image pattern gets the transport's suffix.
    fn topics(
        &mut self,
        d: &NodeParams,
        cameras: &[String],
        image_transport: ImageTransport,
    ) -> TopicParams {
        let suffix = match image_transport {
            ImageTransport::Raw => "",
            ImageTransport::Compressed => "/compressed",
        };
        TopicParams {
            image: self.pattern("topics.image", &d.topics.image, cameras, suffix),
            camera_info: self.pattern("topics.camera_info", &d.topics.camera_info, cameras, ""),
            gps: self.gps_topic(d),
        }
    }

    /// The GPS topic, which takes no camera placeholder.
    fn gps_topic(&mut self, d: &NodeParams) -> String {
        match self.string("topics.gps") {
            Some(gps) => {
                let problem = if gps.contains(CAMERA_PLACEHOLDER) {
                    Some(format!("{CAMERA_PLACEHOLDER} is not substituted here"))
                } else {
                    validate_topic_name(&gps)
                        .err()
                        .map(|e| e.problem.to_string())
                };
                match problem {
                    Some(p) => {
                        self.invalid("topics.gps", ParamValue::String(gps), p);
                        d.topics.gps.clone()
                    }
                    None => gps,
                }
            }
            None => d.topics.gps.clone(),
        }
    }

    /// The frame names; the heading frame must differ from base_link.
    fn frames(&mut self, d: &NodeParams) -> FrameParams {
        let base_link = self.frame("frames.base_link", &d.frames.base_link);
        let mut heading = self.frame("frames.heading", &d.frames.heading);
        if heading == base_link {
            self.invalid(
                "frames.heading",
                ParamValue::String(heading),
                "must differ from frames.base_link (the heading is base_link's yaw in it)",
            );
            heading = d.frames.heading.clone();
        }
        FrameParams { base_link, heading }
    }

    /// The BEV grid: ranges, resolution, and a size the network can take.
    fn grid(&mut self, d: &NodeParams) -> GridParams {
        let range_x = self.range("grid.range_x");
        let range_y = self.range("grid.range_y");
        let resolution = self.double("grid.resolution");
        let res_ok = resolution.is_none_or(|x| x.is_finite() && x > 0.0);
        if let (Some(x), false) = (resolution, res_ok) {
            self.invalid(
                "grid.resolution",
                ParamValue::Double(x),
                "must be a finite number > 0",
            );
        }
        let grid = GridParams {
            range_x: range_x.unwrap_or(d.grid.range_x),
            range_y: range_y.unwrap_or(d.grid.range_y),
            resolution: resolution.filter(|_| res_ok).unwrap_or(d.grid.resolution),
        };
        // Size is checked only on values that passed, so one mistake gives one error.
        if let Err(GridError::TooLarge { cols, rows }) = grid.bev_grid() {
            let (key, range) = if cols > 4096 {
                ("grid.range_x", grid.range_x)
            } else {
                ("grid.range_y", grid.range_y)
            };
            self.invalid(
                key,
                ParamValue::DoubleArray(range.to_vec()),
                format!(
                    "with grid.resolution {} the grid is {cols}×{rows} cells (at most 4096 a side)",
                    grid.resolution
                ),
            );
        }

        grid
    }

    /// The OSM source, cache and rasterisation settings.
    fn osm(&mut self, d: &NodeParams) -> OsmParams {
        let allow_http = self.bool("osm.allow_http").unwrap_or(d.osm.allow_http);
        let overpass_url = match self.string("osm.overpass_url") {
            Some(u) if u.is_empty() => None,
            Some(u) => match crate::osm::overpass::check_url(&u, allow_http) {
                Ok(()) => Some(u),
                Err(reason) => {
                    self.invalid("osm.overpass_url", ParamValue::String(u), reason);
                    d.osm.overpass_url.clone()
                }
            },
            None => d.osm.overpass_url.clone(),
        };
        OsmParams {
            map_file: self.path("osm.map_file", &d.osm.map_file),
            tiles_dir: self.path("osm.tiles_dir", &d.osm.tiles_dir),
            overpass_url,
            allow_http,
            cache_dir: self.path("osm.cache_dir", &d.osm.cache_dir),
            zoom: match self.int("osm.zoom") {
                Some(z) if OSM_ZOOMS.contains(&z) => z as u8,
                Some(z) => {
                    self.invalid(
                        "osm.zoom",
                        ParamValue::Integer(z),
                        format!("must be {} to {}", OSM_ZOOMS.start(), OSM_ZOOMS.end()),
                    );
                    d.osm.zoom
                }
                None => d.osm.zoom,
            },
            timeout: self.checked_double(
                "osm.timeout",
                d.osm.timeout,
                |x| x > 0.0 && x <= MAX_OSM_TIMEOUT_S,
                "must be finite, > 0 and at most 600 s",
            ),
            prefetch_ahead: self.checked_double(
                "osm.prefetch_ahead",
                d.osm.prefetch_ahead,
                |x| (0.0..=MAX_PREFETCH_AHEAD_M).contains(&x),
                "must be finite, >= 0 and at most 5000 m",
            ),
            highways: self.names("osm.highways", &d.osm.highways, false),
            thickness_cells: match self.int("osm.thickness_cells") {
                Some(t) if (1..=MAX_THICKNESS_CELLS).contains(&t) => t as u32,
                Some(t) => {
                    self.invalid(
                        "osm.thickness_cells",
                        ParamValue::Integer(t),
                        format!("must be 1 to {MAX_THICKNESS_CELLS} cells"),
                    );
                    d.osm.thickness_cells
                }
                None => d.osm.thickness_cells,
            },
        }
    }

    /// The network configuration name (lite or paper).
    fn model_config(&mut self, d: &NodeParams) -> ModelConfig {
        match self.string("model.config") {
            Some(s) => ModelConfig::parse(&s).unwrap_or_else(|| {
                self.invalid(
                    "model.config",
                    ParamValue::String(s),
                    "unknown config; expected lite or paper",
                );
                d.model.config
            }),
            None => d.model.config,
        }
    }

    /// The input limits.
    fn limits(&mut self, d: &NodeParams) -> LimitParams {
        LimitParams {
            max_image_pixels: match self.int("limits.max_image_pixels") {
                Some(n) if (1..=MAX_IMAGE_PIXELS_LIMIT).contains(&n) => n as u64,
                Some(n) => {
                    self.invalid(
                        "limits.max_image_pixels",
                        ParamValue::Integer(n),
                        "must be 1 to 268435456 (16384²) pixels",
                    );
                    d.limits.max_image_pixels
                }
                None => d.limits.max_image_pixels,
            },
        }
    }

    /// Every problem found, or none.
    fn finish(self) -> Result<(), ConfigError> {
        if !self.errors.is_empty() {
            // Report in table order so the output reads like the params file.
            let rank = |k: &str| {
                TABLE
                    .iter()
                    .position(|(n, ..)| *n == k)
                    .unwrap_or(TABLE.len())
            };
            let mut errors = self.errors;
            errors.sort_by_key(|e| rank(e.key()));
            return Err(ConfigError { errors });
        }
        Ok(())
    }
}

impl NodeParams {
    /// Builds the typed config from flat parameters; keys not given keep their default.
    ///
    /// Every problem is reported, each naming its key: unknown keys (except `use_sim_time`,
    /// `start_type_description_service` and `qos_overrides.*`, which ROS tools set), wrong types
    /// (an integer is accepted where a double is expected, not the reverse), and bad values.
    pub fn from_values(values: &BTreeMap<String, ParamValue>) -> Result<Self, ConfigError> {
        let d = Self::default();
        let mut r = Reader {
            values,
            errors: Vec::new(),
        };
        r.unknown_keys();
        let cameras = r.cameras(&d);
        let image_transport = r.image_transport(&d);
        let topics = r.topics(&d, &cameras, image_transport);
        let frames = r.frames(&d);
        let rig_file = r.path("rig_file", &d.rig_file);
        let grid = r.grid(&d);
        let ipm = IpmParams {
            plane_height: r.checked_double(
                "ipm.plane_height",
                d.ipm.plane_height,
                |_| true,
                "must be finite",
            ),
            decode_pixels_per_cell: r.checked_double(
                "ipm.decode_pixels_per_cell",
                d.ipm.decode_pixels_per_cell,
                |x| (0.125..=64.0).contains(&x),
                "must be 0.125 to 64 pixels per cell",
            ),
        };

        let osm = r.osm(&d);
        let heading = HeadingParams {
            min_course_distance: r.checked_double(
                "heading.min_course_distance",
                d.heading.min_course_distance,
                |x| x > 0.0,
                "must be a finite distance > 0 m",
            ),
        };

        let sync = SyncParams {
            slop: r.checked_double(
                "sync.slop",
                d.sync.slop,
                |x| x >= 0.0,
                "must be finite and >= 0 s",
            ),
            camera_timeout: r.checked_double(
                "sync.camera_timeout",
                d.sync.camera_timeout,
                |x| x > 0.0,
                "must be finite and > 0 s",
            ),
        };

        let model = ModelParams {
            config: r.model_config(&d),
            weights: r.path("model.weights", &d.model.weights),
        };
        let publish = PublishParams {
            debug_ipm: r.bool("publish.debug_ipm").unwrap_or(d.publish.debug_ipm),
            debug_osm_prior: r
                .bool("publish.debug_osm_prior")
                .unwrap_or(d.publish.debug_osm_prior),
        };
        let limits = r.limits(&d);
        let dds = DdsParams {
            interfaces: r.names("dds.interfaces", &d.dds.interfaces, true),
        };
        let use_sim_time = r.bool("use_sim_time").unwrap_or(d.use_sim_time);

        r.finish()?;
        Ok(Self {
            cameras,
            image_transport,
            topics,
            frames,
            rig_file,
            grid,
            ipm,
            osm,
            heading,
            sync,
            model,
            publish,
            limits,
            dds,
            use_sim_time,
        })
    }

    /// The flat parameters this config is made of (the inverse of [`NodeParams::from_values`]).
    pub fn to_values(&self) -> BTreeMap<String, ParamValue> {
        let s = |v: &str| ParamValue::String(v.to_string());
        let path = |p: &Option<PathBuf>| {
            ParamValue::String(
                p.as_ref()
                    .map(|p| p.to_string_lossy().into_owned())
                    .unwrap_or_default(),
            )
        };
        let list = |v: &[String]| ParamValue::StringArray(v.to_vec());
        [
            ("cameras", list(&self.cameras)),
            ("image_transport", s(self.image_transport.as_str())),
            ("topics.image", s(&self.topics.image)),
            ("topics.camera_info", s(&self.topics.camera_info)),
            ("topics.gps", s(&self.topics.gps)),
            ("frames.base_link", s(&self.frames.base_link)),
            ("frames.heading", s(&self.frames.heading)),
            ("rig_file", path(&self.rig_file)),
            (
                "grid.range_x",
                ParamValue::DoubleArray(self.grid.range_x.to_vec()),
            ),
            (
                "grid.range_y",
                ParamValue::DoubleArray(self.grid.range_y.to_vec()),
            ),
            ("grid.resolution", ParamValue::Double(self.grid.resolution)),
            (
                "ipm.plane_height",
                ParamValue::Double(self.ipm.plane_height),
            ),
            (
                "ipm.decode_pixels_per_cell",
                ParamValue::Double(self.ipm.decode_pixels_per_cell),
            ),
            ("osm.map_file", path(&self.osm.map_file)),
            ("osm.tiles_dir", path(&self.osm.tiles_dir)),
            (
                "osm.overpass_url",
                s(self.osm.overpass_url.as_deref().unwrap_or_default()),
            ),
            ("osm.allow_http", ParamValue::Bool(self.osm.allow_http)),
            ("osm.cache_dir", path(&self.osm.cache_dir)),
            ("osm.zoom", ParamValue::Integer(i64::from(self.osm.zoom))),
            ("osm.timeout", ParamValue::Double(self.osm.timeout)),
            (
                "osm.prefetch_ahead",
                ParamValue::Double(self.osm.prefetch_ahead),
            ),
            ("osm.highways", list(&self.osm.highways)),
            (
                "osm.thickness_cells",
                ParamValue::Integer(i64::from(self.osm.thickness_cells)),
            ),
            (
                "heading.min_course_distance",
                ParamValue::Double(self.heading.min_course_distance),
            ),
            ("sync.slop", ParamValue::Double(self.sync.slop)),
            (
                "sync.camera_timeout",
                ParamValue::Double(self.sync.camera_timeout),
            ),
            ("model.config", s(self.model.config.as_str())),
            ("model.weights", path(&self.model.weights)),
            (
                "publish.debug_ipm",
                ParamValue::Bool(self.publish.debug_ipm),
            ),
            (
                "publish.debug_osm_prior",
                ParamValue::Bool(self.publish.debug_osm_prior),
            ),
            (
                "limits.max_image_pixels",
                ParamValue::Integer(
                    i64::try_from(self.limits.max_image_pixels).unwrap_or(i64::MAX),
                ),
            ),
            ("dds.interfaces", list(&self.dds.interfaces)),
            ("use_sim_time", ParamValue::Bool(self.use_sim_time)),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
    }

    /// Checks a config built in code, with the same rules as [`NodeParams::from_values`].
    pub fn validate(&self) -> Result<(), ConfigError> {
        Self::from_values(&self.to_values()).map(|_| ())
    }

    /// This config with one parameter changed (for `ros2 param set`), if the result is valid.
    pub fn with_value(&self, key: &str, value: ParamValue) -> Result<Self, ConfigError> {
        let mut values = self.to_values();
        values.insert(key.to_string(), value);
        Self::from_values(&values)
    }

    /// Every parameter with its type, default and meaning, in params-file order.
    pub fn descriptors() -> Vec<ParamDescriptor> {
        let defaults = Self::default().to_values();
        TABLE
            .iter()
            .map(|&(name, ty, description, constraints)| ParamDescriptor {
                name,
                ty,
                // Every TABLE name is a to_values key (tested), so the fallback is never used.
                default: defaults
                    .get(name)
                    .cloned()
                    .unwrap_or(ParamValue::String(String::new())),
                description,
                constraints,
            })
            .collect()
    }

    /// The image topic pattern for `camera` (`/compressed` appended for that transport), before
    /// name resolution.
    pub fn image_topic(&self, camera: &str) -> String {
        let base = self.topics.image.replace(CAMERA_PLACEHOLDER, camera);
        match self.image_transport {
            ImageTransport::Raw => base,
            ImageTransport::Compressed => format!("{base}/compressed"),
        }
    }

    /// The `camera_info` topic for `camera`, before name resolution.
    pub fn camera_info_topic(&self, camera: &str) -> String {
        self.topics.camera_info.replace(CAMERA_PLACEHOLDER, camera)
    }
}
