//! ROS 2 params files (`node: ros__parameters: …`) and which of their sections apply to a node.
//!
//! Supported section keys (matched as rclcpp does, against the node's fully qualified name):
//! - `genmapping_node` or `/genmapping_node`: the node in the root namespace (a key without a
//!   leading `/` gets one, so it does *not* match `/car1/genmapping_node`);
//! - `/car1/genmapping_node`, or the same written as nested maps (`car1: genmapping_node:
//!   ros__parameters:`);
//! - `*` as a whole token matches exactly one token (`/*/genmapping_node`), `**` matches any
//!   number of tokens, none included (`/**`, `/**/genmapping_node`, `/car1/**`).
//!
//! Inside `ros__parameters`, nested maps flatten to dotted names and lists become arrays.
//! Sections apply in file order, files in the order given: later values win.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_yaml::Value as Yaml;
use thiserror::Error;

use super::value::{ParamValue, ValueError, from_yaml};

/// The key that ends the node-name path in a params file.
pub const ROS_PARAMETERS: &str = "ros__parameters";

/// A params file that cannot be used.
#[derive(Debug, Error)]
pub enum ParamsFileError {
    /// The file cannot be read.
    #[error("params file {}: {source}", .file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not YAML.
    #[error("params file {}: not valid YAML: {source}", .file.display())]
    Yaml {
        /// The file.
        file: PathBuf,
        /// The parser's message (with line and column).
        source: serde_yaml::Error,
    },
    /// The YAML does not have the `node: ros__parameters: …` shape.
    #[error("params file {}: at `{path}`: {reason}", .file.display())]
    Structure {
        /// The file.
        file: PathBuf,
        /// Where in the file (node path and key).
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// A parameter's value cannot be a ROS parameter value.
    #[error("params file {}: node `{node}`, parameter `{key}`: {source}", .file.display())]
    Value {
        /// The file.
        file: PathBuf,
        /// The section's node key.
        node: String,
        /// The dotted parameter name.
        key: String,
        /// Why.
        source: ValueError,
    },
}

/// One `… ros__parameters:` section.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamsSection {
    /// The node pattern, normalized to start with `/` (`/genmapping_node`, `/**`).
    pub node: String,
    /// The section's parameters, flattened.
    pub values: BTreeMap<String, ParamValue>,
}

/// A parsed params file.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamsFile {
    /// Where it came from (for messages).
    pub file: PathBuf,
    /// Its sections in file order.
    pub sections: Vec<ParamsSection>,
}

/// Whether the node pattern of a params-file section (`/**/genmapping_node`) matches a fully
/// qualified node name (`/car1/genmapping_node`). A pattern without a leading `/` gets one.
pub fn node_pattern_matches(pattern: &str, fqn: &str) -> bool {
    let pattern = pattern.strip_prefix('/').unwrap_or(pattern);
    let fqn = fqn.strip_prefix('/').unwrap_or(fqn);
    let p: Vec<&str> = pattern.split('/').collect();
    let n: Vec<&str> = fqn.split('/').collect();
    tokens_match(&p, &n)
}

/// Whether pattern tokens `p` (`**`: any number of tokens, `*`: one) match name tokens `n`.
///
/// One pass over the pattern with the set of name prefixes matched so far, so the time is
/// |p|·|n| whatever the pattern: trying the ways a `**` can split the name one by one takes
/// exponential time for a key like `/**/**/…/**/x`, and a params file is input.
fn tokens_match(p: &[&str], n: &[&str]) -> bool {
    // reach[j]: the pattern so far matches the first j name tokens.
    let mut reach = vec![false; n.len() + 1];
    reach[0] = true;
    for tok in p {
        let mut next = vec![false; n.len() + 1];
        match *tok {
            "**" => {
                let mut any = false;
                for (j, r) in reach.iter().enumerate() {
                    any |= *r;
                    next[j] = any;
                }
            }
            "*" => next[1..].copy_from_slice(&reach[..n.len()]),
            t => {
                for j in 1..=n.len() {
                    next[j] = reach[j - 1] && n[j - 1] == t;
                }
            }
        }
        reach = next;
    }
    reach[n.len()]
}

fn key_text(key: &Yaml) -> Option<String> {
    match key {
        Yaml::String(s) => Some(s.clone()),
        // `1:` or `true:` as a key is still a name in rcl.
        Yaml::Number(n) => Some(n.to_string()),
        Yaml::Bool(b) => Some(b.to_string()),
        _ => None,
    }
}

impl ParamsFile {
    /// Reads and parses `file`.
    pub fn load(file: impl AsRef<Path>) -> Result<Self, ParamsFileError> {
        let file = file.as_ref();
        let text = crate::files::read_text(file).map_err(|source| ParamsFileError::Io {
            file: file.to_path_buf(),
            source,
        })?;
        Self::parse(&text, file)
    }

    /// Parses params-file text; `file` is only used in messages.
    pub fn parse(text: &str, file: impl AsRef<Path>) -> Result<Self, ParamsFileError> {
        let file = file.as_ref().to_path_buf();
        let doc: Yaml = serde_yaml::from_str(text).map_err(|source| ParamsFileError::Yaml {
            file: file.clone(),
            source,
        })?;
        let mut parsed = Self {
            file,
            sections: Vec::new(),
        };
        match doc {
            // An empty file sets nothing.
            Yaml::Null => {}
            Yaml::Mapping(map) => parsed.walk_nodes("", &map)?,
            _ => return Err(parsed.structure("", "the top level must be a map of node names")),
        }
        Ok(parsed)
    }

    fn structure(&self, path: &str, reason: &str) -> ParamsFileError {
        ParamsFileError::Structure {
            file: self.file.clone(),
            path: if path.is_empty() {
                "/".into()
            } else {
                path.to_string()
            },
            reason: reason.to_string(),
        }
    }

    /// Walks node-name keys down to `ros__parameters`, joining them with `/`.
    fn walk_nodes(
        &mut self,
        prefix: &str,
        map: &serde_yaml::Mapping,
    ) -> Result<(), ParamsFileError> {
        for (key, value) in map {
            let Some(key) = key_text(key) else {
                return Err(self.structure(prefix, "node names must be strings"));
            };
            if key == ROS_PARAMETERS {
                if prefix.is_empty() {
                    return Err(self.structure(
                        ROS_PARAMETERS,
                        "ros__parameters must be under a node name (e.g. genmapping_node: or /**:)",
                    ));
                }
                let mut values = BTreeMap::new();
                match value {
                    Yaml::Null => {}
                    Yaml::Mapping(params) => self.flatten(prefix, "", params, &mut values)?,
                    _ => {
                        return Err(self.structure(
                            &format!("{prefix}/{ROS_PARAMETERS}"),
                            "ros__parameters must be a map",
                        ));
                    }
                }
                self.sections.push(ParamsSection {
                    node: prefix.to_string(),
                    values,
                });
                continue;
            }
            let key = key.trim_matches('/');
            let path = format!("{prefix}/{key}");
            match value {
                Yaml::Mapping(inner) => self.walk_nodes(&path, inner)?,
                // `genmapping_node:` with nothing under it sets nothing.
                Yaml::Null => {}
                _ => {
                    return Err(self.structure(
                        &path,
                        "expected a node name with ros__parameters under it; parameters go in \
                         `<node>: ros__parameters: …`",
                    ));
                }
            }
        }
        Ok(())
    }

    fn flatten(
        &self,
        node: &str,
        prefix: &str,
        map: &serde_yaml::Mapping,
        out: &mut BTreeMap<String, ParamValue>,
    ) -> Result<(), ParamsFileError> {
        for (key, value) in map {
            let Some(key) = key_text(key) else {
                return Err(self.structure(
                    &format!("{node}/{ROS_PARAMETERS}/{prefix}"),
                    "parameter names must be strings",
                ));
            };
            let name = if prefix.is_empty() {
                key
            } else {
                format!("{prefix}.{key}")
            };
            match value {
                Yaml::Mapping(inner) => self.flatten(node, &name, inner, out)?,
                other => {
                    let v = from_yaml(other).map_err(|source| ParamsFileError::Value {
                        file: self.file.clone(),
                        node: node.to_string(),
                        key: name.clone(),
                        source,
                    })?;
                    out.insert(name, v);
                }
            }
        }
        Ok(())
    }

    /// The values of every section matching `fqn`, later sections winning.
    pub fn values_for(&self, fqn: &str) -> BTreeMap<String, ParamValue> {
        let mut out = BTreeMap::new();
        for section in self.sections_for(fqn) {
            out.extend(section.values.iter().map(|(k, v)| (k.clone(), v.clone())));
        }
        out
    }

    /// The sections matching `fqn`, in file order.
    pub fn sections_for<'a>(&'a self, fqn: &'a str) -> impl Iterator<Item = &'a ParamsSection> {
        self.sections
            .iter()
            .filter(move |s| node_pattern_matches(&s.node, fqn))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_patterns_match_like_rclcpp() {
        let yes = [
            ("genmapping_node", "/genmapping_node"),
            ("/genmapping_node", "/genmapping_node"),
            ("/car1/genmapping_node", "/car1/genmapping_node"),
            ("/**", "/genmapping_node"),
            ("/**", "/car1/genmapping_node"),
            ("/**/genmapping_node", "/genmapping_node"),
            ("/**/genmapping_node", "/a/b/genmapping_node"),
            ("/*/genmapping_node", "/car1/genmapping_node"),
            ("/car1/*", "/car1/genmapping_node"),
            ("/car1/**", "/car1/genmapping_node"),
        ];
        for (p, n) in yes {
            assert!(node_pattern_matches(p, n), "{p} should match {n}");
        }
        let no = [
            ("genmapping_node", "/car1/genmapping_node"),
            ("/car2/genmapping_node", "/car1/genmapping_node"),
            ("/other_node", "/genmapping_node"),
            ("/*/genmapping_node", "/genmapping_node"),
            ("/**/other", "/car1/genmapping_node"),
            ("/genmapping", "/genmapping_node"),
        ];
        for (p, n) in no {
            assert!(!node_pattern_matches(p, n), "{p} should not match {n}");
        }
    }

    #[test]
    fn a_key_of_many_double_wildcards_matches_in_linear_time() {
        // Tried split by split, 60 `**` against a 60-token name that fails at the end is
        // beyond any deadline (about 2^60 ways); one pass over the pattern is instant.
        let name = format!("/{}", vec!["a"; 60].join("/"));
        let mut key = "/**".repeat(60);
        key.push_str("/b");
        assert!(!node_pattern_matches(&key, &name));
        key.truncate(key.len() - 2);
        key.push_str("/a");
        assert!(node_pattern_matches(&key, &name));
        assert!(node_pattern_matches(&"/*".repeat(60), &name));
        assert!(!node_pattern_matches(&"/*".repeat(61), &name));
    }

    #[test]
    fn sections_flatten_and_apply_in_order() {
        let text = "
/**:
  ros__parameters:
    sync:
      slop: 0.3
    use_sim_time: true
car1:
  genmapping_node:
    ros__parameters:
      sync: {slop: 0.2, camera_timeout: 5}
      grid:
        range_x: [-40, 40]
other_node:
  ros__parameters:
    sync.slop: 9.0
";
        let f = ParamsFile::parse(text, "t.yaml").unwrap();
        assert_eq!(
            f.sections
                .iter()
                .map(|s| s.node.as_str())
                .collect::<Vec<_>>(),
            ["/**", "/car1/genmapping_node", "/other_node"]
        );
        let v = f.values_for("/car1/genmapping_node");
        assert_eq!(v["sync.slop"], ParamValue::Double(0.2));
        assert_eq!(v["sync.camera_timeout"], ParamValue::Integer(5));
        assert_eq!(v["grid.range_x"], ParamValue::IntegerArray(vec![-40, 40]));
        assert_eq!(v["use_sim_time"], ParamValue::Bool(true));
        assert_eq!(v.len(), 4);
        let root = f.values_for("/genmapping_node");
        assert_eq!(root["sync.slop"], ParamValue::Double(0.3));
        assert_eq!(root.len(), 2);
    }

    #[test]
    fn errors_name_the_file_and_key() {
        let e = ParamsFile::parse(
            "genmapping_node:\n  ros__parameters:\n    cameras: [a, 1]\n",
            "bad.yaml",
        )
        .unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("bad.yaml") && msg.contains("`cameras`"),
            "{msg}"
        );
        assert!(matches!(
            e,
            ParamsFileError::Value { ref key, source: ValueError::MixedList { .. }, .. } if key == "cameras"
        ));

        let e = ParamsFile::parse("genmapping_node:\n  sync.slop: 1\n", "x.yaml").unwrap_err();
        assert!(
            matches!(e, ParamsFileError::Structure { ref path, .. } if path == "/genmapping_node/sync.slop"),
            "{e}"
        );
        let e = ParamsFile::parse("[1, 2]", "x.yaml").unwrap_err();
        assert!(matches!(e, ParamsFileError::Structure { .. }), "{e}");
        let e = ParamsFile::parse("a: [", "broken.yaml").unwrap_err();
        assert!(matches!(e, ParamsFileError::Yaml { .. }) && e.to_string().contains("broken.yaml"));
        let e =
            ParamsFile::parse("n:\n  ros__parameters:\n    rig_file:\n", "null.yaml").unwrap_err();
        assert!(
            matches!(e, ParamsFileError::Value { ref key, source: ValueError::Null, .. } if key == "rig_file"),
            "{e}"
        );
        let e = ParamsFile::load("/nonexistent/p.yaml").unwrap_err();
        assert!(
            matches!(e, ParamsFileError::Io { .. })
                && e.to_string().contains("/nonexistent/p.yaml")
        );
        assert!(
            ParamsFile::parse("", "empty.yaml")
                .unwrap()
                .sections
                .is_empty()
        );
    }
}
