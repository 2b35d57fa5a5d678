//! A real scene as a rosbag2 bag of the topics a vehicle records, plus its ground truth, so
//! that `genmapping replay` scores it and `ros2 bag play` feeds it to the node.
//!
//! Topics (camera names lower-cased, as `params/genmapping.yaml` names them):
//! `/<cam>/image_raw/compressed` (`sensor_msgs/CompressedImage`, the source's JPEG bytes) and
//! `/<cam>/camera_info`, each at the camera's own capture stamp; `/tf_static` (the mounted
//! cameras in `base_link`); `/tf` (`map` → `base_link` at every camera stamp of a frame);
//! `/gps/fix`, `/ground_truth/semantic` (`nav_msgs/OccupancyGrid` in `base_link`, class ids,
//! −1 where nothing is labelled) and `/ground_truth/elements`, stamped with the frame's
//! reference stamp (the newest camera stamp: what the node's synchroniser gives the set).

use std::path::{Path, PathBuf};

use genmapping_msgs::builtin_interfaces::Time;
use genmapping_msgs::genmapping::MapElementArray;
use genmapping_msgs::geometry_msgs::TransformStamped;
use genmapping_msgs::nav_msgs::OccupancyGrid;
use genmapping_msgs::sensor_msgs::{CameraInfo, CompressedImage, NavSatFix, NavSatStatus};
use genmapping_msgs::std_msgs::Header;
use genmapping_msgs::tf2_msgs::TFMessage;

use super::{GT_UNLABELLED, RealError, RealFrame};
use crate::bag::{BagWriter, Qos, Topic};
use crate::geometry::{Rig, transform_from_isometry};
use crate::grid::BevGrid;
use crate::sim::ElementClass;
use crate::sim::bag_out::{truth_elements_msg, truth_grid_msg};

/// `metadata.yaml` `custom_data` key naming the classes the ground truth labels
/// (comma-separated class names); absent: all three.
pub const LABELLED_CLASSES_KEY: &str = "genmapping.ground_truth.labelled_classes";

/// The frame the ego poses are given in (ENU at the scene's geodetic origin).
pub const MAP_FRAME: &str = "map";
/// The vehicle frame.
pub const BASE_LINK: &str = "base_link";

struct CameraTopics {
    image: Topic<CompressedImage>,
    info: Topic<CameraInfo>,
    frame_id: String,
    camera_info: CameraInfo,
}

/// Writes [`RealFrame`]s of one scene into a rosbag2 bag directory.
pub struct RealBagWriter {
    writer: BagWriter,
    cameras: Vec<CameraTopics>,
    tf_static: Topic<TFMessage>,
    tf: Topic<TFMessage>,
    gps: Topic<NavSatFix>,
    semantic: Topic<OccupancyGrid>,
    elements: Topic<MapElementArray>,
    static_transforms: TFMessage,
    wrote_static: bool,
    grid: BevGrid,
}

/// One message of a frame, to be written in stamp order.
enum Msg<'a> {
    Image(usize, &'a [u8]),
    Info(usize),
    Tf(nalgebra::Isometry3<f64>),
}

fn header(stamp_ns: i64, frame_id: &str) -> Header {
    Header {
        stamp: Time::from_nanos(stamp_ns),
        frame_id: frame_id.to_string(),
    }
}

fn log_time(stamp_ns: i64) -> u64 {
    u64::try_from(stamp_ns).unwrap_or(0)
}

impl RealBagWriter {
    /// Creates the bag directory `dir` (it must not exist) for frames of `mounted`'s cameras,
    /// with ground truth that labels the classes in `labelled`.
    pub fn create(
        dir: &Path,
        mounted: &Rig,
        grid: BevGrid,
        labelled: &[ElementClass],
    ) -> Result<Self, RealError> {
        let mut writer = BagWriter::create(dir)?;
        let names: Vec<&str> = labelled.iter().map(|c| c.name()).collect();
        writer.set_custom_data(LABELLED_CLASSES_KEY, &names.join(","));
        let mut cameras = Vec::with_capacity(mounted.cameras.len());
        let mut static_transforms = TFMessage::default();
        for cam in &mounted.cameras {
            let name = cam.model.name.to_lowercase();
            let image = writer.add_topic(&format!("/{name}/image_raw/compressed"), Qos::SENSOR)?;
            let info = writer.add_topic(&format!("/{name}/camera_info"), Qos::SENSOR)?;
            static_transforms.transforms.push(TransformStamped {
                header: header(0, BASE_LINK),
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
            grid,
        })
    }

    /// The directory written until [`RealBagWriter::finish`].
    pub fn partial_path(&self) -> PathBuf {
        self.writer.partial_path().to_path_buf()
    }

    /// Writes one frame: images and calibration at their own stamps, the ego poses, then the
    /// fix and the ground truth at the reference stamp.
    pub fn write_frame(&mut self, frame: &RealFrame) -> Result<(), RealError> {
        if frame.images.len() != self.cameras.len() {
            return Err(RealError::BadArgument(format!(
                "frame {} has {} images, the bag was made for {} cameras",
                frame.index,
                frame.images.len(),
                self.cameras.len()
            )));
        }
        if frame.gt.len() != self.grid.len() {
            return Err(RealError::BadArgument(format!(
                "frame {}: {} ground-truth cells for a {}-cell grid",
                frame.index,
                frame.gt.len(),
                self.grid.len()
            )));
        }
        let first_stamp = frame
            .images
            .iter()
            .map(|i| i.stamp_ns)
            .chain(frame.ego_poses.iter().map(|p| p.0))
            .min()
            .unwrap_or(frame.stamp_ns);
        if !self.wrote_static {
            for t in &mut self.static_transforms.transforms {
                t.header.stamp = Time::from_nanos(first_stamp);
            }
            self.writer.write(
                &self.tf_static,
                log_time(first_stamp),
                &self.static_transforms,
            )?;
            self.wrote_static = true;
        }
        let mut msgs: Vec<(i64, Msg<'_>)> = Vec::new();
        for (k, img) in frame.images.iter().enumerate() {
            msgs.push((img.stamp_ns, Msg::Info(k)));
            msgs.push((img.stamp_ns, Msg::Image(k, &img.jpeg)));
        }
        for (stamp, pose) in &frame.ego_poses {
            msgs.push((*stamp, Msg::Tf(*pose)));
        }
        // Stable: at one stamp the pose comes first, then camera_info before its image.
        msgs.sort_by_key(|(s, m)| (*s, matches!(m, Msg::Image(..) | Msg::Info(_))));
        for (stamp, m) in msgs {
            let t = log_time(stamp);
            match m {
                Msg::Image(k, jpeg) => {
                    let cam = &self.cameras[k];
                    let msg = CompressedImage {
                        header: header(stamp, &cam.frame_id),
                        format: "jpeg".into(),
                        data: jpeg.to_vec(),
                    };
                    self.writer.write(&cam.image, t, &msg)?;
                }
                Msg::Info(k) => {
                    let cam = &self.cameras[k];
                    let mut info = cam.camera_info.clone();
                    info.header = header(stamp, &cam.frame_id);
                    self.writer.write(&cam.info, t, &info)?;
                }
                Msg::Tf(pose) => {
                    let tf = TFMessage {
                        transforms: vec![TransformStamped {
                            header: header(stamp, MAP_FRAME),
                            child_frame_id: BASE_LINK.into(),
                            transform: transform_from_isometry(&pose),
                        }],
                    };
                    self.writer.write(&self.tf, t, &tf)?;
                }
            }
        }
        let (stamp, t) = (frame.stamp_ns, log_time(frame.stamp_ns));
        let fix = NavSatFix {
            header: header(stamp, "gps"),
            status: NavSatStatus {
                status: NavSatStatus::STATUS_FIX,
                service: NavSatStatus::SERVICE_GPS,
            },
            latitude: frame.gps.lat,
            longitude: frame.gps.lon,
            altitude: frame.gps.alt,
            position_covariance: [0.0; 9],
            position_covariance_type: NavSatFix::COVARIANCE_TYPE_UNKNOWN,
        };
        self.writer.write(&self.gps, t, &fix)?;
        let cells = frame
            .gt
            .iter()
            .map(|&c| if c == GT_UNLABELLED { -1 } else { c as i8 })
            .collect();
        let grid = truth_grid_msg(Time::from_nanos(stamp), &self.grid, cells);
        self.writer.write(&self.semantic, t, &grid)?;
        let elements = truth_elements_msg(Time::from_nanos(stamp), &frame.elements);
        self.writer.write(&self.elements, t, &elements)?;
        Ok(())
    }

    /// Finishes the bag (footer, `metadata.yaml`, rename into place); returns its directory.
    pub fn finish(self) -> Result<PathBuf, RealError> {
        Ok(self.writer.finish()?)
    }
}
