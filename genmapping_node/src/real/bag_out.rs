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

use super::{GT_UNLABELLED, RealError, RealFrame};
use crate::bag::BagWriter;
use crate::classes::ElementClass;
use crate::geometry::{Rig, transform_from_isometry};
use crate::grid::BevGrid;
use crate::sim::bag_out::{CameraFrameImage, ImageFormat, VehicleTopics};

/// `metadata.yaml` `custom_data` key naming the classes the ground truth labels
/// (comma-separated class names); absent: all three.
pub const LABELLED_CLASSES_KEY: &str = "genmapping.ground_truth.labelled_classes";

/// Writes [`RealFrame`]s of one scene into a rosbag2 bag directory.
pub struct RealBagWriter {
    writer: BagWriter,
    topics: VehicleTopics,
    grid: BevGrid,
}

/// One message of a frame, to be written in stamp order.
enum Msg<'a> {
    Image(usize, &'a [u8]),
    Info(usize),
    Tf(nalgebra::Isometry3<f64>),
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
        let topics = VehicleTopics::create(&mut writer, mounted, ImageFormat::Jpeg)?;
        Ok(Self {
            writer,
            topics,
            grid,
        })
    }

    /// Writes one frame: images and calibration at their own stamps, the ego poses, then the
    /// fix and the ground truth at the reference stamp.
    pub fn write_frame(&mut self, frame: &RealFrame) -> Result<(), RealError> {
        if frame.images.len() != self.topics.cameras() {
            return Err(RealError::BadArgument(format!(
                "frame {} has {} images, the bag was made for {} cameras",
                frame.index,
                frame.images.len(),
                self.topics.cameras()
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
        let w = &mut self.writer;
        self.topics.write_static(w, Time::from_nanos(first_stamp))?;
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
            let t = Time::from_nanos(stamp);
            match m {
                Msg::Image(k, jpeg) => {
                    let image = CameraFrameImage::Jpeg {
                        format: "jpeg",
                        data: jpeg.to_vec(),
                    };
                    self.topics.write_image(w, k, t, image)?;
                }
                Msg::Info(k) => self.topics.write_camera_info(w, k, t)?,
                Msg::Tf(pose) => self
                    .topics
                    .write_pose(w, t, transform_from_isometry(&pose))?,
            }
        }
        let stamp = Time::from_nanos(frame.stamp_ns);
        self.topics.write_fix(w, stamp, &frame.gps)?;
        let cells = frame
            .gt
            .iter()
            .map(|&c| if c == GT_UNLABELLED { -1 } else { c as i8 })
            .collect();
        self.topics
            .write_truth(w, stamp, &self.grid, cells, &frame.elements)?;
        Ok(())
    }

    /// Finishes the bag (footer, `metadata.yaml`, rename into place); returns its directory.
    pub fn finish(self) -> Result<PathBuf, RealError> {
        Ok(self.writer.finish()?)
    }
}
