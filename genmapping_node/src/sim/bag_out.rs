//! Simulated frames as a rosbag2 bag: the topics a vehicle records, plus the ground truth.
//!
//! Topics (camera names lower-cased, frames from the rig):
//! `/<cam>/image_raw` (`sensor_msgs/Image`, rgb8) or `/<cam>/image_raw/compressed`
//! (`sensor_msgs/CompressedImage`, JPEG), `/<cam>/camera_info`, `/tf_static` (one transform per
//! camera, `base_link` → its optical frame), `/tf` (`map` → `base_link`), `/gps/fix`,
//! `/ground_truth/semantic` (`nav_msgs/OccupancyGrid` in `base_link`, cell value = class id 0–3)
//! and `/ground_truth/elements` (`genmapping_msgs/MapElementArray`), all stamped like the images.

use std::io::Cursor;
use std::path::{Path, PathBuf};

use genmapping_msgs::builtin_interfaces::Time;
use genmapping_msgs::genmapping::{MapElement as MapElementMsg, MapElementArray};
use genmapping_msgs::geometry_msgs::{Point, Pose, Quaternion, TransformStamped};
use genmapping_msgs::nav_msgs::{MapMetaData, OccupancyGrid};
use genmapping_msgs::sensor_msgs::{CameraInfo, CompressedImage, Image, NavSatFix, NavSatStatus};
use genmapping_msgs::std_msgs::Header;
use genmapping_msgs::tf2_msgs::TFMessage;

use super::{MapElement, SimError, SimFrame};
use crate::bag::{BagWriter, Qos, Topic};
use crate::geometry::{Rig, transform_from_isometry};
use crate::grid::BevGrid;

/// Stamp of frame 0: a fixed instant, so the same seed gives the same bag.
pub const SIM_EPOCH_NS: i64 = 1_700_000_000_000_000_000;

/// JPEG quality of `--compressed` images (what image_transport uses by default is 95).
const JPEG_QUALITY: u8 = 90;

/// How images are recorded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    /// `sensor_msgs/Image`, rgb8, on `/<cam>/image_raw`.
    Raw,
    /// `sensor_msgs/CompressedImage`, JPEG, on `/<cam>/image_raw/compressed`.
    Jpeg,
}

enum ImageTopic {
    Raw(Topic<Image>),
    Jpeg(Topic<CompressedImage>),
}

struct CameraTopics {
    image: ImageTopic,
    info: Topic<CameraInfo>,
    frame_id: String,
    camera_info: CameraInfo,
}

/// Writes [`SimFrame`]s of one rig into a rosbag2 bag directory.
pub struct SimBagWriter {
    writer: BagWriter,
    cameras: Vec<CameraTopics>,
    tf_static: Topic<TFMessage>,
    tf: Topic<TFMessage>,
    gps: Topic<NavSatFix>,
    semantic: Topic<OccupancyGrid>,
    elements: Topic<MapElementArray>,
    static_transforms: TFMessage,
    wrote_static: bool,
}

fn stamp_of(frame: &SimFrame) -> (Time, u64) {
    let ns = SIM_EPOCH_NS + (frame.stamp_s * 1e9).round() as i64;
    (Time::from_nanos(ns), ns.max(0) as u64)
}

fn header(stamp: Time, frame_id: &str) -> Header {
    Header {
        stamp,
        frame_id: frame_id.to_string(),
    }
}

fn yaw_quaternion(yaw: f64) -> Quaternion {
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: (yaw / 2.0).sin(),
        w: (yaw / 2.0).cos(),
    }
}

/// The `/ground_truth/semantic` message: one class id per cell of `grid` (−1 where nothing is
/// labelled), in `base_link`.
pub fn truth_grid_msg(stamp: Time, grid: &BevGrid, cells: Vec<i8>) -> OccupancyGrid {
    OccupancyGrid {
        header: header(stamp, "base_link"),
        info: MapMetaData {
            map_load_time: stamp,
            resolution: grid.resolution as f32,
            width: grid.cols as u32,
            height: grid.rows as u32,
            origin: Pose {
                position: Point {
                    x: grid.x_min,
                    y: grid.y_min,
                    z: 0.0,
                },
                orientation: Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0,
                },
            },
        },
        data: cells,
    }
}

/// The `/ground_truth/elements` message of elements in `base_link`.
pub fn truth_elements_msg(stamp: Time, elements: &[MapElement]) -> MapElementArray {
    MapElementArray {
        header: header(stamp, "base_link"),
        elements: elements
            .iter()
            .map(|e| MapElementMsg {
                class_id: e.class.id(),
                id: e.id,
                confidence: 1.0,
                closed: e.closed,
                points: e
                    .points
                    .iter()
                    .map(|p| Point {
                        x: p[0],
                        y: p[1],
                        z: 0.0,
                    })
                    .collect(),
            })
            .collect(),
    }
}

impl SimBagWriter {
    /// Creates the bag directory `dir` (it must not exist) for frames rendered through `rig`.
    pub fn create(dir: &Path, rig: &Rig, images: ImageFormat) -> Result<Self, SimError> {
        let mut writer = BagWriter::create(dir)?;
        let mut cameras = Vec::with_capacity(rig.cameras.len());
        let mut static_transforms = TFMessage::default();
        for cam in &rig.cameras {
            let name = cam.model.name.to_lowercase();
            let image = match images {
                ImageFormat::Raw => {
                    ImageTopic::Raw(writer.add_topic(&format!("/{name}/image_raw"), Qos::SENSOR)?)
                }
                ImageFormat::Jpeg => ImageTopic::Jpeg(
                    writer.add_topic(&format!("/{name}/image_raw/compressed"), Qos::SENSOR)?,
                ),
            };
            let info = writer.add_topic(&format!("/{name}/camera_info"), Qos::SENSOR)?;
            static_transforms.transforms.push(TransformStamped {
                header: header(Time::default(), "base_link"),
                child_frame_id: cam.model.frame_id.clone(),
                transform: transform_from_isometry(&cam.base_link_from_camera),
            });
            cameras.push(CameraTopics {
                image,
                info,
                frame_id: cam.model.frame_id.clone(),
                camera_info: cam.model.to_camera_info(),
            });
        }
        Ok(Self {
            tf_static: writer.add_topic("/tf_static", Qos::LATCHED)?,
            tf: writer.add_topic("/tf", Qos::RELIABLE_VOLATILE)?,
            gps: writer.add_topic("/gps/fix", Qos::SENSOR)?,
            semantic: writer.add_topic("/ground_truth/semantic", Qos::LATCHED)?,
            elements: writer.add_topic("/ground_truth/elements", Qos::LATCHED)?,
            writer,
            cameras,
            static_transforms,
            wrote_static: false,
        })
    }

    /// Writes one frame: images, calibration, transforms, GPS and ground truth.
    pub fn write_frame(&mut self, frame: &SimFrame) -> Result<(), SimError> {
        let (stamp, ns) = stamp_of(frame);
        if !self.wrote_static {
            for t in &mut self.static_transforms.transforms {
                t.header.stamp = stamp;
            }
            self.writer
                .write(&self.tf_static, ns, &self.static_transforms)?;
            self.wrote_static = true;
        }
        if frame.images.len() != self.cameras.len() {
            return Err(SimError::BadArgument(format!(
                "frame {} has {} images, the bag was made for {} cameras",
                frame.index,
                frame.images.len(),
                self.cameras.len()
            )));
        }
        for (cam, img) in self.cameras.iter().zip(&frame.images) {
            let head = header(stamp, &cam.frame_id);
            match &cam.image {
                ImageTopic::Raw(topic) => {
                    let msg = Image {
                        header: head.clone(),
                        height: img.height as u32,
                        width: img.width as u32,
                        encoding: "rgb8".into(),
                        is_bigendian: 0,
                        step: (img.width * 3) as u32,
                        data: img.rgb.clone(),
                    };
                    self.writer.write(topic, ns, &msg)?;
                }
                ImageTopic::Jpeg(topic) => {
                    let mut jpeg = Vec::new();
                    image::codecs::jpeg::JpegEncoder::new_with_quality(
                        &mut Cursor::new(&mut jpeg),
                        JPEG_QUALITY,
                    )
                    .encode(
                        &img.rgb,
                        img.width as u32,
                        img.height as u32,
                        image::ExtendedColorType::Rgb8,
                    )
                    .map_err(|e| SimError::Image {
                        path: format!("{} of frame {}", img.name, frame.index).into(),
                        reason: e.to_string(),
                    })?;
                    let msg = CompressedImage {
                        header: head.clone(),
                        format: "rgb8; jpeg compressed bgr8".into(),
                        data: jpeg,
                    };
                    self.writer.write(topic, ns, &msg)?;
                }
            }
            let mut info = cam.camera_info.clone();
            info.header = head;
            self.writer.write(&cam.info, ns, &info)?;
        }
        let pose = TransformStamped {
            header: header(stamp, "map"),
            child_frame_id: "base_link".into(),
            transform: genmapping_msgs::geometry_msgs::Transform {
                translation: genmapping_msgs::geometry_msgs::Vector3 {
                    x: frame.pose.x,
                    y: frame.pose.y,
                    z: 0.0,
                },
                rotation: yaw_quaternion(frame.pose.yaw),
            },
        };
        self.writer.write(
            &self.tf,
            ns,
            &TFMessage {
                transforms: vec![pose],
            },
        )?;
        let var = frame.gps.sigma_m * frame.gps.sigma_m;
        let fix = NavSatFix {
            header: header(stamp, "gps"),
            status: NavSatStatus {
                status: NavSatStatus::STATUS_FIX,
                service: NavSatStatus::SERVICE_GPS,
            },
            latitude: frame.gps.lat,
            longitude: frame.gps.lon,
            altitude: frame.gps.alt,
            position_covariance: [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, 4.0 * var],
            position_covariance_type: NavSatFix::COVARIANCE_TYPE_DIAGONAL_KNOWN,
        };
        self.writer.write(&self.gps, ns, &fix)?;
        let cells = frame.gt.iter().map(|&c| c as i8).collect();
        let grid = truth_grid_msg(stamp, &frame.grid, cells);
        self.writer.write(&self.semantic, ns, &grid)?;
        let elements = truth_elements_msg(stamp, &frame.elements);
        self.writer.write(&self.elements, ns, &elements)?;
        Ok(())
    }

    /// Finishes the bag (footer, `metadata.yaml`, rename into place); returns its directory.
    pub fn finish(self) -> Result<PathBuf, SimError> {
        Ok(self.writer.finish()?)
    }
}
