//! Writes the seed corpora of the fuzz targets (`fuzz/corpus/<target>/seed-*`): small valid
//! inputs of each parser, from the repository's fixtures and configuration files.
//!
//! `cargo run -p tests --example fuzz_seeds -- fuzz/corpus` (from the workspace root)

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use genmapping::geometry::{Rig, transform_from_isometry};
use genmapping::osm::tile_cache::DiskCache;
use genmapping::osm::tiles::ways_to_osm_xml;
use genmapping::osm::{OsmMap, TileId};
use genmapping_msgs::builtin_interfaces::Time;
use genmapping_msgs::cdr;
use genmapping_msgs::geometry_msgs::TransformStamped;
use genmapping_msgs::sensor_msgs::{CompressedImage, Image, NavSatFix, NavSatStatus};
use genmapping_msgs::std_msgs::Header;
use genmapping_msgs::tf2_msgs::TFMessage;

#[path = "../../fuzz/src/targets.rs"]
#[allow(dead_code)]
mod targets;

struct Out(PathBuf);

impl Out {
    fn put(&self, target: &str, name: &str, bytes: &[u8]) -> Result<()> {
        let dir = self.0.join(target);
        std::fs::create_dir_all(&dir)?;
        std::fs::write(dir.join(format!("seed-{name}")), bytes)
            .with_context(|| format!("{target}/{name}"))
    }
}

fn prefixed(tag: u8, bytes: &[u8]) -> Vec<u8> {
    let mut v = vec![tag];
    v.extend_from_slice(bytes);
    v
}

fn read(p: impl AsRef<Path>) -> Result<Vec<u8>> {
    let p = p.as_ref();
    std::fs::read(p).with_context(|| p.display().to_string())
}

/// A small test picture: a grey road with two white lines.
fn picture(w: u32, h: u32) -> image::RgbImage {
    image::RgbImage::from_fn(w, h, |x, y| {
        let line = x % (w / 4).max(1) < 2 && y > h / 2;
        if line {
            image::Rgb([230, 230, 230])
        } else {
            image::Rgb([90, 90, 95])
        }
    })
}

fn jpeg(w: u32, h: u32) -> Result<Vec<u8>> {
    let mut v = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut v, 80).encode_image(&picture(w, h))?;
    Ok(v)
}

fn png(w: u32, h: u32) -> Result<Vec<u8>> {
    let mut v = std::io::Cursor::new(Vec::new());
    picture(w, h).write_to(&mut v, image::ImageFormat::Png)?;
    Ok(v.into_inner())
}

fn stamp(ns: i64) -> Time {
    Time {
        sec: (ns / 1_000_000_000) as i32,
        nanosec: (ns % 1_000_000_000) as u32,
    }
}

/// One `ingest` record: `[kind][len: u16 LE][bytes]`.
fn record(out: &mut Vec<u8>, kind: u8, bytes: &[u8]) {
    out.push(kind);
    out.extend_from_slice(&(bytes.len() as u16).to_le_bytes());
    out.extend_from_slice(bytes);
}

/// The CDR fixtures of every message type, both byte orders, tagged with the type's index.
fn cdr_seeds(out: &Out, fixtures: &Path) -> Result<()> {
    for (i, name) in targets::CDR_TYPES.iter().enumerate() {
        for suffix in ["cdr", "be.cdr"] {
            let bytes = read(fixtures.join(format!("cdr/{name}.{suffix}")))?;
            out.put(
                "cdr",
                &format!("{name}.{suffix}"),
                &prefixed(i as u8, &bytes),
            )?;
        }
    }
    Ok(())
}

/// Images: JPEG and PNG bytes, and raw images of two encodings with a padded step.
fn image_seeds(out: &Out) -> Result<()> {
    out.put("image", "jpeg", &prefixed(0, &jpeg(32, 24)?))?;
    out.put("image", "png", &prefixed(1, &png(32, 24)?))?;
    for (encoding, channels) in [("rgb8", 3u32), ("mono8", 1)] {
        let (w, h) = (8u32, 6u32);
        let step = w * channels + 4;
        let img = Image {
            height: h,
            width: w,
            encoding: encoding.into(),
            step,
            data: (0..step * h).map(|i| i as u8).collect(),
            ..Default::default()
        };
        out.put("image", encoding, &prefixed(2, &cdr::encode(&img)?))?;
    }
    Ok(())
}

/// The first stamp of the drive seeds, ns.
const T0: i64 = 1_700_000_000_000_000_000;

/// One map → base_link transform at `ns`, `x` metres along.
fn odom(ns: i64, x: f64) -> TFMessage {
    TFMessage {
        transforms: vec![TransformStamped {
            header: Header {
                stamp: stamp(ns),
                frame_id: "map".into(),
            },
            child_frame_id: "base_link".into(),
            transform: genmapping_msgs::geometry_msgs::Transform {
                translation: genmapping_msgs::geometry_msgs::Vector3 { x, y: 0.0, z: 0.0 },
                ..Default::default()
            },
        }],
    }
}

/// Calibration and TF of the `small` rig: one CameraInfo per camera, the static transforms
/// and one odometry message; returns the static transforms.
fn calibration_and_tf_seeds(out: &Out, small: &Rig) -> Result<TFMessage> {
    let mut statics = Vec::new();
    for (i, cam) in small.cameras.iter().enumerate() {
        let info = cam.model.to_camera_info();
        out.put("camera_info", &format!("{i}"), &cdr::encode(&info)?)?;
        statics.push(TransformStamped {
            header: Header {
                stamp: stamp(0),
                frame_id: "base_link".into(),
            },
            child_frame_id: info.header.frame_id.clone(),
            transform: transform_from_isometry(&cam.base_link_from_camera),
        });
    }
    let tf_static = TFMessage {
        transforms: statics.clone(),
    };
    out.put("tf", "static", &prefixed(0xFF, &cdr::encode(&tf_static)?))?;
    out.put("tf", "odom", &prefixed(0, &cdr::encode(&odom(T0, 1.0))?))?;
    Ok(tf_static)
}

/// A GPS fix in Helsinki at `ns`.
fn fix_at(ns: i64) -> NavSatFix {
    NavSatFix {
        header: Header {
            stamp: stamp(ns),
            frame_id: "gps".into(),
        },
        status: NavSatStatus {
            status: NavSatStatus::STATUS_FIX,
            service: 1,
        },
        latitude: 60.166,
        longitude: 24.938,
        ..Default::default()
    }
}

/// A drive as the node receives it: calibration, TF, a fix, then two camera sets.
fn ingest_seed(out: &Out, small: &Rig, tf_static: &TFMessage) -> Result<()> {
    let mut drive = Vec::new();
    for (i, cam) in small.cameras.iter().take(4).enumerate() {
        record(
            &mut drive,
            i as u8,
            &cdr::encode(&cam.model.to_camera_info())?,
        );
    }
    record(&mut drive, 13, &cdr::encode(tf_static)?);
    let jpg = jpeg(64, 36)?;
    for k in 0..2i64 {
        let ns = T0 + k * 83_000_000;
        record(&mut drive, 12, &cdr::encode(&odom(ns, k as f64))?);
        record(&mut drive, 14, &cdr::encode(&fix_at(ns))?);
        for (i, cam) in small.cameras.iter().take(4).enumerate() {
            let img = CompressedImage {
                header: Header {
                    stamp: stamp(ns),
                    frame_id: cam.model.frame_id.clone(),
                },
                format: "jpeg".into(),
                data: jpg.clone(),
            };
            record(&mut drive, 4 + i as u8, &cdr::encode(&img)?);
        }
    }
    out.put("ingest", "drive", &drive)
}

/// Bags: the committed rosbags-written files.
fn bag_seeds(out: &Out, fixtures: &Path) -> Result<()> {
    for (target, file) in [
        ("mcap", "bags/rosbags_mcap/rosbags_mcap.mcap"),
        ("mcap", "bags/rosbags_zstd/rosbags_zstd.mcap"),
        ("db3", "bags/rosbags_db3/rosbags_db3.db3"),
        ("bag_metadata", "bags/rosbags_mcap/metadata.yaml"),
    ] {
        let name = Path::new(file)
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or(file);
        out.put(target, name, &read(fixtures.join(file))?)?;
    }
    Ok(())
}

/// OSM: the Annankatu extract as PBF, a few of its ways as a small XML tile, and that tile
/// as a cache entry the way the cache writes it.
fn osm_seeds(out: &Out, root: &Path) -> Result<()> {
    let data = root.join("genmapping_node/tests/data");
    out.put(
        "pbf",
        "annankatu",
        &read(data.join("helsinki_annankatu.osm.pbf"))?,
    )?;
    let map = OsmMap::load(
        data.join("helsinki_annankatu.osm"),
        &["residential".to_string()],
    )?;
    let xml = ways_to_osm_xml(map.ways().iter().take(4));
    out.put("osm_xml", "ways", &xml)?;

    // A tile cache entry as the cache writes it.
    let dir = tempfile::tempdir()?;
    let cache = DiskCache::new(dir.path(), 1 << 20);
    let tile = TileId::new(16, 37_300, 18_950).context("tile")?;
    let entry = cache.put(tile, "https://overpass.example/api/interpreter", &xml)?;
    out.put("tile_cache", "entry", &read(entry)?)
}

/// Configuration: params files, `--ros-args` lines, rigs, networks and the head of the
/// default weights.
fn config_seeds(out: &Out, root: &Path) -> Result<()> {
    for f in ["genmapping.yaml", "genmapping_online.yaml"] {
        out.put("params_file", f, &read(root.join("params").join(f))?)?;
    }
    out.put(
        "params_file",
        "wildcards",
        b"/**:\n  ros__parameters:\n    sync:\n      slop: 0.1\n/ns/*:\n  ros__parameters:\n    cameras: [CAM_FRONT]\n",
    )?;
    for (name, line) in [
        (
            "remaps",
            "--ros-args\0-r\0__node:=mapper\0-r\0__ns:=/car\0-r\0~/map/divider:=/lanes",
        ),
        (
            "params",
            "--ros-args\0-p\0sync.slop:=0.2\0-p\0cameras:=[CAM_FRONT,CAM_BACK]\0--log-level\0debug\0--",
        ),
    ] {
        out.put("ros_args", name, line.as_bytes())?;
    }
    for f in ["nuscenes.yaml", "argoverse2.yaml"] {
        out.put("rig", f, &read(root.join("params/rigs").join(f))?)?;
    }
    for f in ["lite.yaml", "baseline.yaml", "paper.yaml"] {
        out.put("network", f, &read(root.join("params/models").join(f))?)?;
    }
    // The default weights' header and the start of its data (a whole file is 7 MB).
    let w = read(root.join("params/weights/genmapping_lite.bpk"))?;
    out.put("weights", "lite-head", &w[..w.len().min(40_000)])
}

fn main() -> Result<()> {
    let out = Out(PathBuf::from(
        std::env::args()
            .nth(1)
            .context("usage: fuzz_seeds OUT_DIR")?,
    ));
    let root = tests::workspace_root();
    let fixtures = tests::fixtures_dir();

    cdr_seeds(&out, &fixtures)?;
    image_seeds(&out)?;
    // Calibration and TF of the nuScenes rig, at a small image size.
    let rig = Rig::load(&root.join("params/rigs/nuscenes.yaml"))?;
    let sizes: Vec<(u32, u32)> = rig.cameras.iter().map(|_| (64, 36)).collect();
    let small = rig.resized(&sizes)?;
    let tf_static = calibration_and_tf_seeds(&out, &small)?;
    ingest_seed(&out, &small, &tf_static)?;
    bag_seeds(&out, &fixtures)?;
    osm_seeds(&out, &root)?;
    config_seeds(&out, &root)
}
