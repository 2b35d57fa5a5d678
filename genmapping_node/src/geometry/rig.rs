//! Rigs: the cameras of a vehicle with their poses in `base_link`, from a rig YAML file or
//! assembled from `CameraInfo` + TF.

use std::path::Path;

use genmapping_msgs::geometry_msgs::Transform;
use genmapping_msgs::sensor_msgs::CameraInfo;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use super::{CameraModel, Distortion, GeometryError};

/// One camera of a rig: intrinsics and the pose of its optical frame in `base_link`.
#[derive(Debug, Clone, PartialEq)]
pub struct RigCamera {
    /// Intrinsics at the current image size.
    pub model: CameraModel,
    /// Pose of the optical frame (z forward, x right, y down) in `base_link`.
    pub base_link_from_camera: Isometry3<f64>,
}

impl RigCamera {
    /// A rig camera from a `CameraInfo` and its `base_link → optical frame` transform (TF).
    pub fn from_camera_info(
        name: &str,
        info: &CameraInfo,
        base_link_from_camera: &Transform,
        image_size: Option<(u32, u32)>,
    ) -> Result<Self, GeometryError> {
        Ok(Self {
            model: CameraModel::from_camera_info(name, info, image_size)?,
            base_link_from_camera: isometry_from_transform(name, base_link_from_camera)?,
        })
    }

    /// The camera's optical centre in `base_link`.
    pub fn position(&self) -> nalgebra::Point3<f64> {
        self.base_link_from_camera.translation.vector.into()
    }
}

/// The cameras of one vehicle.
#[derive(Debug, Clone, PartialEq)]
pub struct Rig {
    /// Rig name (e.g. `nuscenes`).
    pub name: String,
    /// Where the calibration comes from, with its licence (a rig file's `source:`; empty when
    /// unknown, e.g. a rig assembled from live `camera_info`).
    pub source: String,
    /// Cameras in a fixed order (the order of the file or of the `cameras` parameter).
    pub cameras: Vec<RigCamera>,
}

/// The pose of a camera in a rig file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PoseFile {
    translation: [f64; 3],
    rotation_xyzw: [f64; 4],
}

/// One camera in a rig file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraFile {
    name: String,
    frame_id: String,
    width: u32,
    height: u32,
    distortion_model: String,
    k: [f64; 9],
    #[serde(default)]
    d: Vec<f64>,
    base_link_from_camera: PoseFile,
}

/// A rig file (`params/rigs/*.yaml`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RigFile {
    rig: String,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    source: String,
    cameras: Vec<CameraFile>,
}

impl Rig {
    /// Loads a rig YAML file (format in `params/README.md`).
    pub fn load(path: &Path) -> Result<Self, GeometryError> {
        let text = crate::files::read_text(path).map_err(|e| GeometryError::RigFile {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::from_yaml(&text).map_err(|e| match e {
            GeometryError::RigFile { reason, .. } => GeometryError::RigFile {
                path: path.display().to_string(),
                reason,
            },
            other => GeometryError::RigFile {
                path: path.display().to_string(),
                reason: other.to_string(),
            },
        })
    }

    /// Parses a rig from YAML text.
    pub fn from_yaml(text: &str) -> Result<Self, GeometryError> {
        let file: RigFile = serde_yaml::from_str(text).map_err(|e| GeometryError::RigFile {
            path: "<yaml>".into(),
            reason: e.to_string(),
        })?;
        if file.cameras.is_empty() {
            return Err(GeometryError::RigFile {
                path: "<yaml>".into(),
                reason: "no cameras".into(),
            });
        }
        let mut cameras = Vec::with_capacity(file.cameras.len());
        for c in &file.cameras {
            if cameras.iter().any(|r: &RigCamera| r.model.name == c.name) {
                return Err(GeometryError::RigFile {
                    path: "<yaml>".into(),
                    reason: format!("camera name {} appears twice", c.name),
                });
            }
            let distortion = Distortion::from_ros(&c.name, &c.distortion_model, &c.d)?;
            let model =
                CameraModel::new(&c.name, &c.frame_id, c.width, c.height, &c.k, distortion)?;
            let t = &c.base_link_from_camera;
            let pose = isometry_from_parts(&c.name, t.translation, t.rotation_xyzw)?;
            cameras.push(RigCamera {
                model,
                base_link_from_camera: pose,
            });
        }
        Ok(Self {
            name: file.rig,
            source: file.source,
            cameras,
        })
    }

    /// Writes the rig back as YAML in the same format, its `source:` (attribution) included.
    pub fn to_yaml(&self) -> String {
        let file = RigFile {
            rig: self.name.clone(),
            source: self.source.clone(),
            cameras: self
                .cameras
                .iter()
                .map(|c| {
                    let (model, d) = c.model.distortion.to_ros();
                    let q = c.base_link_from_camera.rotation.quaternion();
                    CameraFile {
                        name: c.model.name.clone(),
                        frame_id: c.model.frame_id.clone(),
                        width: c.model.width,
                        height: c.model.height,
                        distortion_model: model.into(),
                        k: c.model.k(),
                        d,
                        base_link_from_camera: PoseFile {
                            translation: c.base_link_from_camera.translation.vector.into(),
                            rotation_xyzw: [q.i, q.j, q.k, q.w],
                        },
                    }
                })
                .collect(),
        };
        // Serializing plain numbers and strings cannot fail.
        serde_yaml::to_string(&file).unwrap_or_default()
    }

    /// The camera called `name` (case-insensitive, as topic names are lower-case).
    pub fn camera(&self, name: &str) -> Option<&RigCamera> {
        self.cameras
            .iter()
            .find(|c| c.model.name.eq_ignore_ascii_case(name))
    }

    /// The same rig with every camera resized to the given image sizes (one per camera, in order).
    pub fn resized(&self, sizes: &[(u32, u32)]) -> Result<Self, GeometryError> {
        let mut out = self.clone();
        for (cam, &(w, h)) in out.cameras.iter_mut().zip(sizes) {
            if (cam.model.width, cam.model.height) != (w, h) {
                cam.model = cam.model.resized(w, h)?;
            }
        }
        Ok(out)
    }
}

/// The isometry a `geometry_msgs/Transform` describes (the quaternion is normalized).
pub fn isometry_from_transform(
    camera: &str,
    t: &Transform,
) -> Result<Isometry3<f64>, GeometryError> {
    isometry_from_parts(
        camera,
        [t.translation.x, t.translation.y, t.translation.z],
        [t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w],
    )
}

/// The `geometry_msgs/Transform` of an isometry.
pub fn transform_from_isometry(iso: &Isometry3<f64>) -> Transform {
    let mut t = Transform::default();
    let v = iso.translation.vector;
    let q = iso.rotation.quaternion();
    t.translation.x = v.x;
    t.translation.y = v.y;
    t.translation.z = v.z;
    t.rotation.x = q.i;
    t.rotation.y = q.j;
    t.rotation.z = q.k;
    t.rotation.w = q.w;
    t
}

fn isometry_from_parts(
    camera: &str,
    translation: [f64; 3],
    xyzw: [f64; 4],
) -> Result<Isometry3<f64>, GeometryError> {
    let bad = |reason: String| GeometryError::Pose {
        camera: camera.to_string(),
        reason,
    };
    if translation.iter().chain(&xyzw).any(|v| !v.is_finite()) {
        return Err(bad(format!(
            "translation {translation:?} / rotation {xyzw:?} is not finite"
        )));
    }
    let q = Quaternion::new(xyzw[3], xyzw[0], xyzw[1], xyzw[2]);
    let n = q.norm();
    if n < 1e-9 {
        return Err(bad("rotation quaternion is zero".into()));
    }
    Ok(Isometry3::from_parts(
        Translation3::new(translation[0], translation[1], translation[2]),
        UnitQuaternion::from_quaternion(q),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    fn rig_path(name: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../params/rigs/{name}.yaml"))
    }

    #[test]
    fn real_rigs_load() {
        let nu = Rig::load(&rig_path("nuscenes")).unwrap();
        assert_eq!(nu.cameras.len(), 6);
        let front = nu.camera("cam_front").unwrap();
        assert_eq!((front.model.width, front.model.height), (1600, 900));
        // The front camera looks forward: its optical z axis is ≈ base_link +x.
        let z = front.base_link_from_camera.rotation * Vector3::z();
        assert!(z.x > 0.99, "{z:?}");
        // And its optical y axis (down in the image) points ≈ −z in base_link.
        let y = front.base_link_from_camera.rotation * Vector3::y();
        assert!(y.z < -0.99, "{y:?}");
        let av = Rig::load(&rig_path("argoverse2")).unwrap();
        assert_eq!(av.cameras.len(), 7);
        assert!(matches!(
            av.cameras[0].model.distortion,
            Distortion::PlumbBob { .. }
        ));
    }

    #[test]
    fn yaml_round_trip() {
        let nu = Rig::load(&rig_path("argoverse2")).unwrap();
        let again = Rig::from_yaml(&nu.to_yaml()).unwrap();
        // The attribution and licence of the calibration travel with it.
        assert!(nu.source.contains("CC BY-NC-SA 4.0"), "{}", nu.source);
        assert_eq!(again.source, nu.source);
        assert_eq!(again.cameras.len(), nu.cameras.len());
        for (a, b) in again.cameras.iter().zip(&nu.cameras) {
            assert_eq!(a.model, b.model);
            let p = Point3::new(3.0, -1.0, 0.5);
            assert!((a.base_link_from_camera * p - b.base_link_from_camera * p).norm() < 1e-12);
        }
    }

    #[test]
    fn bad_rig_files_name_file_and_camera() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("nope.yaml");
        let e = Rig::load(&missing).unwrap_err().to_string();
        assert!(e.contains("nope.yaml"), "{e}");
        let text = std::fs::read_to_string(rig_path("nuscenes")).unwrap();
        let broken = text.replacen("1272.5979470598488, 0.0, 826", "0.0, 0.0, 826", 1);
        let p = dir.path().join("broken.yaml");
        std::fs::write(&p, broken).unwrap();
        let e = Rig::load(&p).unwrap_err().to_string();
        assert!(
            e.contains("broken.yaml") && e.contains("CAM_FRONT_LEFT"),
            "{e}"
        );
        let p = dir.path().join("garbage.yaml");
        std::fs::write(&p, "rig: x\ncameras: [1, 2").unwrap();
        assert!(
            Rig::load(&p)
                .unwrap_err()
                .to_string()
                .contains("garbage.yaml")
        );
        let zero_q = text.replacen(
            "[-0.67362665, 0.21214015, -0.21122827, 0.6757265]",
            "[0, 0, 0, 0]",
            1,
        );
        let e = Rig::from_yaml(&zero_q).unwrap_err().to_string();
        assert!(e.contains("CAM_FRONT_LEFT") && e.contains("zero"), "{e}");
    }

    #[test]
    fn from_camera_info_and_tf_matches_the_rig_file() {
        let nu = Rig::load(&rig_path("nuscenes")).unwrap();
        for cam in &nu.cameras {
            let info = cam.model.to_camera_info();
            let tf = transform_from_isometry(&cam.base_link_from_camera);
            let again = RigCamera::from_camera_info(&cam.model.name, &info, &tf, None).unwrap();
            assert_eq!(again.model, cam.model);
            let p = Point3::new(10.0, 2.0, 0.0);
            assert!(
                (again.base_link_from_camera * p - cam.base_link_from_camera * p).norm() < 1e-9
            );
        }
    }
}
