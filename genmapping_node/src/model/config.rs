//! Network configurations: the shipped `lite` and `paper` files in `params/models/`, or any
//! YAML file of the same form.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::ModelError;

/// The shapes of a GenMapping network (docs/DESIGN.md, Network).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkConfig {
    /// Name, e.g. `lite`.
    pub name: String,
    /// Width every camera image is resized to for the perspective branch (multiple of 8).
    pub camera_width: usize,
    /// Height every camera image is resized to (multiple of 8).
    pub camera_height: usize,
    /// Channels C of the principal branch at stride 4 (stage i has C·2ⁱ).
    pub dim: usize,
    /// VSS blocks per encoder stage (strides 4, 8, 16, 32).
    pub encoder_depths: [usize; 4],
    /// VSS blocks per decoder stage (strides 32, 16, 8, 4).
    pub decoder_depths: [usize; 4],
    /// State size N of the selective scans.
    pub d_state: usize,
    /// Inner width of a VSS block as a multiple of its channels.
    pub expand: usize,
    /// ERFNet widths at strides 2, 4, 8.
    pub perspective_widths: [usize; 3],
    /// ERFNet non-bottleneck-1D blocks at stride 4.
    pub perspective_stage2_blocks: usize,
    /// ERFNet dilations of the stride-8 blocks.
    pub perspective_stage3_dilations: Vec<usize>,
    /// ERFNet dropout at strides 4 and 8 (ERFNet: 0.03, 0.3).
    pub perspective_dropout: [f64; 2],
    /// Channels of the three `L_d8` convs of the prior branch.
    pub prior_d8: [usize; 3],
    /// Channels of the first two `L_d4` convs (the third gives 8·dim).
    pub prior_d4: [usize; 2],
    /// Whether the sparse prior (OSM) branch is part of the network.
    pub use_prior: bool,
    /// Whether the dense perspective branch is part of the network.
    pub use_perspective: bool,
    /// How camera images reach the BEV: GenMapping's IPM, or the baseline's learned MLP.
    #[serde(default)]
    pub view_transform: ViewTransform,
    /// The MLP view transform's shape (with `view_transform: mlp` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mlp_view: Option<MlpViewConfig>,
    /// How the IPM image's colours are normalised before the network sees them.
    #[serde(default)]
    pub ipm_normalization: IpmNormalization,
    /// Whether the network also predicts the drivable area, whose edge the pipeline takes as a
    /// second estimate of the road boundary.
    #[serde(default)]
    pub drivable_head: bool,
}

/// Normalisation of the IPM image.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IpmNormalization {
    /// One fixed mean and scale for every image ([`super::input::PIXEL_MEAN`], `PIXEL_STD`).
    #[default]
    Global,
    /// Each cell against the mean and spread of the seen cells around it
    /// ([`super::input::LOCAL_NORM_RADIUS`]): exposure, colour cast, shading and shadows drop
    /// out, markings and curbs (local contrast) stay.
    Local,
}

/// How the camera images are brought into the BEV grid.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ViewTransform {
    /// GenMapping: IPM of the images (principal branch) and of the perspective features, from
    /// the live calibration.
    #[default]
    Ipm,
    /// The camera-baked baseline (HDMapNet): an MLP from perspective features to camera-frame
    /// BEV patches, placed with the extrinsics; no IPM anywhere in the network.
    Mlp,
}

/// Shape of the baseline's MLP view transform.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MlpViewConfig {
    /// Patch cells along the camera's heading, at 4 grid cells each.
    pub patch_rows: usize,
    /// Patch cells across the heading, centred on the camera.
    pub patch_cols: usize,
    /// Hidden width of the MLP.
    pub hidden: usize,
}

/// Names of the configurations shipped in `params/models/`.
pub const BUILTIN: [&str; 3] = ["lite", "paper", "baseline"];

const LITE: &str = include_str!("../../../params/models/lite.yaml");
const PAPER: &str = include_str!("../../../params/models/paper.yaml");
const BASELINE: &str = include_str!("../../../params/models/baseline.yaml");

/// Stride of the deepest encoder stage; inputs are padded to a multiple of it.
pub const DEEPEST_STRIDE: usize = 32;

/// Stride of the perspective features and of the grid they are IPM'd onto.
pub const FEATURE_STRIDE: usize = 8;

impl NetworkConfig {
    /// A shipped configuration by name, or a YAML file by path.
    pub fn named(name_or_path: &str) -> Result<Self, ModelError> {
        match name_or_path {
            "lite" => Self::parse(LITE, "params/models/lite.yaml"),
            "paper" => Self::parse(PAPER, "params/models/paper.yaml"),
            "baseline" => Self::parse(BASELINE, "params/models/baseline.yaml"),
            path => {
                let text =
                    crate::files::read_text(Path::new(path)).map_err(|e| ModelError::Config {
                        source_name: path.to_owned(),
                        reason: format!("cannot read it ({e}); built-in names are {BUILTIN:?}"),
                    })?;
                Self::parse(&text, path)
            }
        }
    }

    /// A configuration from YAML text; `source_name` names it in errors.
    pub fn parse(text: &str, source_name: &str) -> Result<Self, ModelError> {
        let cfg: Self = serde_yaml::from_str(text).map_err(|e| ModelError::Config {
            source_name: source_name.to_owned(),
            reason: e.to_string(),
        })?;
        cfg.validate().map_err(|reason| ModelError::Config {
            source_name: source_name.to_owned(),
            reason,
        })?;
        Ok(cfg)
    }

    /// Loads a configuration file.
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        Self::named(&path.to_string_lossy())
    }

    fn validate(&self) -> Result<(), String> {
        let mult8 = |v: usize| v > 0 && v.is_multiple_of(FEATURE_STRIDE);
        if !mult8(self.camera_width) || !mult8(self.camera_height) {
            return Err(format!(
                "camera size {}x{} must be positive multiples of 8",
                self.camera_width, self.camera_height
            ));
        }
        if self.dim < 2 || !self.dim.is_multiple_of(2) {
            return Err(format!("dim {} must be even and ≥ 2", self.dim));
        }
        if self.d_state == 0 || self.expand == 0 {
            return Err("d_state and expand must be > 0".into());
        }
        let [a, b, c] = self.perspective_widths;
        if !(3 < a && a < b && b < c) {
            return Err(format!(
                "perspective_widths {:?} must grow from 3",
                self.perspective_widths
            ));
        }
        if self
            .perspective_dropout
            .iter()
            .any(|p| !(0.0..1.0).contains(p))
        {
            return Err(format!(
                "perspective_dropout {:?} must lie in [0, 1)",
                self.perspective_dropout
            ));
        }
        if self.prior_d8.contains(&0) || self.prior_d4.contains(&0) {
            return Err("prior channel counts must be > 0".into());
        }
        match (self.view_transform, &self.mlp_view) {
            (ViewTransform::Ipm, None) => {}
            (ViewTransform::Ipm, Some(_)) => {
                return Err("mlp_view is set but view_transform is ipm".into());
            }
            (ViewTransform::Mlp, None) => {
                return Err("view_transform mlp needs mlp_view".into());
            }
            (ViewTransform::Mlp, Some(m)) => {
                if m.patch_rows == 0 || m.patch_cols == 0 || m.hidden == 0 {
                    return Err(format!("mlp_view {m:?} must have positive sizes"));
                }
                // The perspective merge of Tri-EM goes through feature IPM, which the
                // camera-baked baseline does not have.
                if self.use_perspective {
                    return Err(
                        "view_transform mlp feeds the perspective features through the MLP; \
                         use_perspective (the feature-IPM merge) must be false"
                            .into(),
                    );
                }
            }
        }
        Ok(())
    }

    /// Channels of the deepest features F_en (8·dim).
    pub fn deep_channels(&self) -> usize {
        self.dim * 8
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_configs_parse() {
        let lite = NetworkConfig::named("lite").unwrap();
        assert_eq!(lite.name, "lite");
        assert_eq!(lite.deep_channels(), 192);
        let paper = NetworkConfig::named("paper").unwrap();
        assert_eq!(paper.dim, 96);
        assert_eq!(paper.encoder_depths, [2, 2, 9, 2]);
        let base = NetworkConfig::named("baseline").unwrap();
        assert_eq!(base.view_transform, ViewTransform::Mlp);
        assert!(!base.use_perspective);
        // The baseline differs from lite only in how the images reach the BEV.
        let as_lite = NetworkConfig {
            name: "lite".into(),
            use_perspective: true,
            view_transform: ViewTransform::Ipm,
            mlp_view: None,
            ..base
        };
        assert_eq!(as_lite, lite);
    }

    #[test]
    fn view_transform_and_mlp_view_must_agree() {
        let text = LITE.replace("view_transform: ipm", "view_transform: mlp");
        let err = NetworkConfig::parse(&text, "m.yaml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("needs mlp_view"), "{err}");
        let text = format!("{text}\nmlp_view: {{patch_rows: 4, patch_cols: 4, hidden: 8}}\n");
        let err = NetworkConfig::parse(&text, "m.yaml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("use_perspective"), "{err}");
    }

    #[test]
    fn bad_configs_name_the_file_and_reason() {
        let text = LITE.replace("camera_width: 176", "camera_width: 170");
        let err = NetworkConfig::parse(&text, "x.yaml")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("x.yaml") && err.contains("multiples of 8"),
            "{err}"
        );
        let err = NetworkConfig::named("/nonexistent/cfg.yaml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("/nonexistent/cfg.yaml"), "{err}");
        let text = format!("{LITE}\nbogus: 1\n");
        assert!(NetworkConfig::parse(&text, "y.yaml").is_err());
    }
}
