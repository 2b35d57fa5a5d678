//! Network configurations: the shipped `lite` and `paper` files in `params/models/`, or any
//! YAML file of the same form.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::ModelError;

/// The shapes of a GenMapping network (DESIGN.md "The network").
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
}

/// Names of the configurations shipped in `params/models/`.
pub const BUILTIN: [&str; 2] = ["lite", "paper"];

const LITE: &str = include_str!("../../../params/models/lite.yaml");
const PAPER: &str = include_str!("../../../params/models/paper.yaml");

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
            path => {
                let text = std::fs::read_to_string(path).map_err(|e| ModelError::Config {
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
