//! Stores a converted real scene: the dataset (format version 2) and, optionally, its bag.
//!
//! Both are written beside their final paths (`OUT.partial`, `BAG.partial`) and renamed into
//! place only when the whole scene is in, so a conversion that fails or is interrupted leaves
//! nothing at `OUT` or `BAG`; a failure removes what it had started.

use std::path::{Path, PathBuf};

use super::bag_out::RealBagWriter;
use super::{RealError, RealFrame, RealScene};
use crate::sim::SimError;
use crate::sim::dataset::{
    DatasetWriter, FrameFiles, FrameMeta, ImageData, ImageFileFormat, Manifest,
};

/// File name, in a converted dataset, of the node parameters its bag needs.
pub const NODE_PARAMS_FILE: &str = "node_params.yaml";

/// Writes one scene's frames into a dataset and, optionally, a bag.
pub struct RealWriter {
    out: PathBuf,
    partial: PathBuf,
    dataset: Option<DatasetWriter>,
    bag: Option<RealBagWriter>,
    bag_partial: Option<PathBuf>,
    first_stamp_ns: i64,
    finished: bool,
}

/// `path` with `.partial` appended to its last component.
pub fn partial_of(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".partial");
    path.with_file_name(name)
}

impl RealWriter {
    /// Starts the dataset `out` (must not exist; written as `out.partial` until
    /// [`RealWriter::finish`]) and, with `bag`, a rosbag2 bag there; `first` gives the cameras.
    pub fn create(
        out: &Path,
        bag: Option<&Path>,
        scene: &RealScene,
        first: &RealFrame,
    ) -> Result<Self, RealError> {
        if out.exists() {
            return Err(RealError::BadArgument(format!(
                "output folder {} already exists",
                out.display()
            )));
        }
        let partial = partial_of(out);
        if partial.exists() {
            return Err(RealError::BadArgument(format!(
                "{} exists (an unfinished earlier conversion?): remove it first",
                partial.display()
            )));
        }
        if let Some(b) = bag {
            let bp = partial_of(b);
            if b.exists() || bp.exists() {
                return Err(RealError::BadArgument(format!(
                    "bag {} (or {}) already exists",
                    b.display(),
                    bp.display()
                )));
            }
        }
        let rig = &first.mounted;
        let manifest = Manifest {
            world: "real".into(),
            labelled_classes: Some(scene.labelled.clone()),
            osm_file: None,
            image_format: ImageFileFormat::Jpeg,
            pv_gt: false,
            per_frame_calibration: true,
            provenance: Some(scene.provenance.clone()),
            rig: scene.rig_name.clone(),
            ..Manifest::new(
                rig,
                scene.grid,
                [scene.geo_origin.lat_deg, scene.geo_origin.lon_deg],
            )
        };
        let mut w = Self {
            out: out.to_path_buf(),
            partial: partial.clone(),
            dataset: None,
            bag: None,
            bag_partial: None,
            first_stamp_ns: first.stamp_ns,
            finished: false,
        };
        if let Some(parent) = partial.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|source| RealError::Io {
                path: parent.to_path_buf(),
                source,
            })?;
        }
        w.dataset = Some(DatasetWriter::create(&partial, manifest, rig, None)?);
        let names: Vec<String> = rig.cameras.iter().map(|c| c.model.name.clone()).collect();
        let params = partial.join(NODE_PARAMS_FILE);
        crate::atomic::write_atomic(&params, node_params_yaml(&names).as_bytes()).map_err(
            |source| RealError::Io {
                path: params.clone(),
                source,
            },
        )?;
        if let Some(b) = bag {
            w.bag_partial = Some(partial_of(b));
            w.bag = Some(RealBagWriter::create(b, rig, scene.grid, &scene.labelled)?);
        }
        Ok(w)
    }

    /// Writes one frame into the dataset and the bag.
    pub fn write(&mut self, frame: &RealFrame) -> Result<(), RealError> {
        let Some(dataset) = self.dataset.as_mut() else {
            return Err(RealError::BadArgument("writer already finished".into()));
        };
        let meta = FrameMeta {
            index: frame.index,
            stamp_s: (frame.stamp_ns - self.first_stamp_ns) as f64 * 1e-9,
            pose: frame.pose,
            gps: frame.gps,
            dropped: vec![false; frame.images.len()],
            stamp_ns: Some(frame.stamp_ns),
            camera_stamps_ns: Some(frame.images.iter().map(|i| i.stamp_ns).collect()),
        };
        let files = FrameFiles {
            meta,
            images: frame
                .images
                .iter()
                .map(|i| ImageData::Jpeg {
                    name: &i.camera,
                    bytes: &i.jpeg,
                })
                .collect(),
            perspective_gt: None,
            drivable: (!frame.drivable.is_empty()).then_some(frame.drivable.as_slice()),
            gt: &frame.gt,
            elements: &frame.elements,
            rig: Some(&frame.rig),
        };
        dataset.write_files(&files)?;
        if let Some(bag) = self.bag.as_mut() {
            bag.write_frame(frame)?;
        }
        Ok(())
    }

    /// Finishes the bag and renames the dataset into place; returns the dataset folder.
    pub fn finish(mut self) -> Result<PathBuf, RealError> {
        if let Some(bag) = self.bag.take() {
            bag.finish()?;
        }
        self.dataset.take();
        std::fs::rename(&self.partial, &self.out).map_err(|source| {
            RealError::Dataset(SimError::Io {
                path: self.out.clone(),
                source,
            })
        })?;
        self.finished = true;
        Ok(self.out.clone())
    }
}

impl Drop for RealWriter {
    fn drop(&mut self) {
        if self.finished {
            return;
        }
        // A conversion that did not finish leaves nothing behind: a partial dataset or bag of
        // a scene would pass for the whole of it.
        self.bag.take();
        if let Some(bp) = &self.bag_partial {
            let _ = std::fs::remove_dir_all(bp);
        }
        self.dataset.take();
        let _ = std::fs::remove_dir_all(&self.partial);
    }
}

/// The node parameters a converted bag needs (a params file the node and `replay` read): its
/// cameras, on compressed image topics.
pub fn node_params_yaml(cameras: &[String]) -> String {
    let names: Vec<String> = cameras.iter().map(|c| c.to_lowercase()).collect();
    format!(
        "genmapping_node:\n  ros__parameters:\n    cameras: [{}]\n    image_transport: compressed\n",
        names.join(", ")
    )
}
