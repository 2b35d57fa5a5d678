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
use genmapping_msgs::genmapping::MapElementArray;
use genmapping_msgs::geometry_msgs::{Quaternion, Transform, TransformStamped, Vector3};
use genmapping_msgs::nav_msgs::{MapMetaData, OccupancyGrid};
use genmapping_msgs::sensor_msgs::{CameraInfo, CompressedImage, Image, NavSatFix, NavSatStatus};
use genmapping_msgs::std_msgs::Header;
use genmapping_msgs::tf2_msgs::TFMessage;

use super::{GpsFix, MapElement, SimError, SimFrame};
use crate::bag::{BagError, BagWriter, Qos, Topic};
use crate::frontend::convert::{element_msg, map_info};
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

/// The topics a vehicle records, plus the ground truth, on one bag: the layout that
/// simulated drives and converted real scenes share, so the node and `replay` read both alike.
pub struct VehicleTopics {
    cameras: Vec<CameraTopics>,
    tf_static: Topic<TFMessage>,
    tf: Topic<TFMessage>,
    gps: Topic<NavSatFix>,
    semantic: Topic<OccupancyGrid>,
    elements: Topic<MapElementArray>,
    /// The cameras' mountings, until they are written once.
    static_transforms: Option<TFMessage>,
}

/// The bag log time of a message stamped `stamp` (negative stamps at 0).
fn log_ns(stamp: Time) -> u64 {
    u64::try_from(stamp.as_nanos()).unwrap_or(0)
}

impl VehicleTopics {
    /// Adds the topics of `rig`'s cameras (images as `images`) and the shared ones to `writer`.
    pub fn create(
        writer: &mut BagWriter,
        rig: &Rig,
        images: ImageFormat,
    ) -> Result<Self, BagError> {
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
            cameras,
            static_transforms: Some(static_transforms),
        })
    }

    /// Number of cameras.
    pub fn cameras(&self) -> usize {
        self.cameras.len()
    }

    /// Writes `/tf_static` stamped `stamp`, the first time only.
    pub fn write_static(&mut self, w: &mut BagWriter, stamp: Time) -> Result<(), BagError> {
        if let Some(mut tf) = self.static_transforms.take() {
            for t in &mut tf.transforms {
                t.header.stamp = stamp;
            }
            w.write(&self.tf_static, log_ns(stamp), &tf)?;
        }
        Ok(())
    }

    fn camera(&self, w: &BagWriter, k: usize) -> Result<&CameraTopics, BagError> {
        self.cameras.get(k).ok_or_else(|| BagError::Write {
            path: w.path().to_path_buf(),
            reason: format!("camera {k} of a bag made for {}", self.cameras.len()),
        })
    }

    /// Writes camera `k`'s calibration stamped `stamp`.
    pub fn write_camera_info(
        &self,
        w: &mut BagWriter,
        k: usize,
        stamp: Time,
    ) -> Result<(), BagError> {
        let cam = self.camera(w, k)?;
        let mut info = cam.camera_info.clone();
        info.header = header(stamp, &cam.frame_id);
        w.write(&cam.info, log_ns(stamp), &info)
    }

    /// Writes camera `k`'s image stamped `stamp`: RGB8 pixels on a raw topic, or their
    /// `jpeg` (with its CompressedImage `format`) on a compressed one.
    pub fn write_image(
        &self,
        w: &mut BagWriter,
        k: usize,
        stamp: Time,
        image: CameraFrameImage<'_>,
    ) -> Result<(), BagError> {
        let cam = self.camera(w, k)?;
        let head = header(stamp, &cam.frame_id);
        match (&cam.image, image) {
            (ImageTopic::Raw(topic), CameraFrameImage::Rgb { width, height, rgb }) => {
                let msg = Image {
                    header: head,
                    height: height as u32,
                    width: width as u32,
                    encoding: "rgb8".into(),
                    is_bigendian: 0,
                    step: (width * 3) as u32,
                    data: rgb.to_vec(),
                };
                w.write(topic, log_ns(stamp), &msg)
            }
            (ImageTopic::Jpeg(topic), CameraFrameImage::Jpeg { format, data }) => {
                let msg = CompressedImage {
                    header: head,
                    format: format.into(),
                    data,
                };
                w.write(topic, log_ns(stamp), &msg)
            }
            _ => Err(BagError::Write {
                path: w.path().to_path_buf(),
                reason: format!("camera {k}: image of another transport than its topic"),
            }),
        }
    }

    /// Writes `map` → `base_link` stamped `stamp`.
    pub fn write_pose(
        &self,
        w: &mut BagWriter,
        stamp: Time,
        pose: Transform,
    ) -> Result<(), BagError> {
        let tf = TFMessage {
            transforms: vec![TransformStamped {
                header: header(stamp, "map"),
                child_frame_id: "base_link".into(),
                transform: pose,
            }],
        };
        w.write(&self.tf, log_ns(stamp), &tf)
    }

    /// Writes the GPS fix stamped `stamp`: a diagonal covariance of its `sigma_m`, or unknown
    /// covariance for an exact fix (`sigma_m` 0).
    pub fn write_fix(&self, w: &mut BagWriter, stamp: Time, gps: &GpsFix) -> Result<(), BagError> {
        let var = gps.sigma_m * gps.sigma_m;
        let (position_covariance, position_covariance_type) = if var > 0.0 {
            (
                [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, 4.0 * var],
                NavSatFix::COVARIANCE_TYPE_DIAGONAL_KNOWN,
            )
        } else {
            ([0.0; 9], NavSatFix::COVARIANCE_TYPE_UNKNOWN)
        };
        let fix = NavSatFix {
            header: header(stamp, "gps"),
            status: NavSatStatus {
                status: NavSatStatus::STATUS_FIX,
                service: NavSatStatus::SERVICE_GPS,
            },
            latitude: gps.lat,
            longitude: gps.lon,
            altitude: gps.alt,
            position_covariance,
            position_covariance_type,
        };
        w.write(&self.gps, log_ns(stamp), &fix)
    }

    /// Writes the ground truth stamped `stamp`: a class id per cell of `grid` (−1 where
    /// nothing is labelled) and the elements in `base_link`.
    pub fn write_truth(
        &self,
        w: &mut BagWriter,
        stamp: Time,
        grid: &BevGrid,
        cells: Vec<i8>,
        elements: &[MapElement],
    ) -> Result<(), BagError> {
        w.write(
            &self.semantic,
            log_ns(stamp),
            &truth_grid_msg(stamp, grid, cells),
        )?;
        w.write(
            &self.elements,
            log_ns(stamp),
            &truth_elements_msg(stamp, elements),
        )
    }
}

/// One camera image handed to [`VehicleTopics::write_image`].
#[derive(Debug, Clone)]
pub enum CameraFrameImage<'a> {
    /// RGB8 pixels, for a raw topic.
    Rgb {
        /// Width, pixels.
        width: usize,
        /// Height, pixels.
        height: usize,
        /// Row-major RGB8.
        rgb: &'a [u8],
    },
    /// A JPEG, for a compressed topic.
    Jpeg {
        /// The CompressedImage `format` field.
        format: &'static str,
        /// The JPEG bytes.
        data: Vec<u8>,
    },
}

/// Writes [`SimFrame`]s of one rig into a rosbag2 bag directory.
pub struct SimBagWriter {
    writer: BagWriter,
    topics: VehicleTopics,
    images: ImageFormat,
}

fn stamp_of(frame: &SimFrame) -> Time {
    Time::from_nanos(SIM_EPOCH_NS + (frame.stamp_s * 1e9).round() as i64)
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
fn truth_grid_msg(stamp: Time, grid: &BevGrid, cells: Vec<i8>) -> OccupancyGrid {
    OccupancyGrid {
        header: header(stamp, "base_link"),
        info: MapMetaData {
            map_load_time: stamp,
            ..map_info(grid, 0.0)
        },
        data: cells,
    }
}

/// The `/ground_truth/elements` message of elements in `base_link`.
fn truth_elements_msg(stamp: Time, elements: &[MapElement]) -> MapElementArray {
    MapElementArray {
        header: header(stamp, "base_link"),
        elements: elements
            .iter()
            .map(|e| element_msg(e.class, e.id, 1.0, e.closed, &e.points, 0.0))
            .collect(),
    }
}

impl SimBagWriter {
    /// Creates the bag directory `dir` (it must not exist) for frames rendered through `rig`.
    pub fn create(dir: &Path, rig: &Rig, images: ImageFormat) -> Result<Self, SimError> {
        let mut writer = BagWriter::create(dir)?;
        let topics = VehicleTopics::create(&mut writer, rig, images)?;
        Ok(Self {
            writer,
            topics,
            images,
        })
    }

    /// Writes one frame: images, calibration, transforms, GPS and ground truth.
    pub fn write_frame(&mut self, frame: &SimFrame) -> Result<(), SimError> {
        let stamp = stamp_of(frame);
        let w = &mut self.writer;
        self.topics.write_static(w, stamp)?;
        if frame.images.len() != self.topics.cameras() {
            return Err(SimError::BadArgument(format!(
                "frame {} has {} images, the bag was made for {} cameras",
                frame.index,
                frame.images.len(),
                self.topics.cameras()
            )));
        }
        for (k, img) in frame.images.iter().enumerate() {
            let image = match self.images {
                ImageFormat::Raw => CameraFrameImage::Rgb {
                    width: img.width,
                    height: img.height,
                    rgb: &img.rgb,
                },
                ImageFormat::Jpeg => {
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
                    CameraFrameImage::Jpeg {
                        format: "rgb8; jpeg compressed bgr8",
                        data: jpeg,
                    }
                }
            };
            self.topics.write_image(w, k, stamp, image)?;
            self.topics.write_camera_info(w, k, stamp)?;
        }
        let pose = Transform {
            translation: Vector3 {
                x: frame.pose.x,
                y: frame.pose.y,
                z: 0.0,
            },
            rotation: yaw_quaternion(frame.pose.yaw),
        };
        self.topics.write_pose(w, stamp, pose)?;
        self.topics.write_fix(w, stamp, &frame.gps)?;
        let cells = frame.gt.iter().map(|&c| c as i8).collect();
        self.topics
            .write_truth(w, stamp, &frame.grid, cells, &frame.elements)?;
        Ok(())
    }

    /// Finishes the bag (footer, `metadata.yaml`, rename into place); returns its directory.
    pub fn finish(self) -> Result<PathBuf, SimError> {
        Ok(self.writer.finish()?)
    }
}
