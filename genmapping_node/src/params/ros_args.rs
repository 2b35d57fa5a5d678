//! The ROS 2 command line: `--ros-args … [--]`, which ros2-client does not parse.
//!
//! Supported inside a ROS section (several sections allowed; `--` ends one):
//! `--params-file FILE`, `-p`/`--param [NODE:]NAME:=VALUE`, `-r`/`--remap [NODE:]FROM:=TO`
//! (with `__node:=NAME`, `__name:=NAME`, `__ns:=/NS`), `--log-level [LOGGER:=]LEVEL`,
//! `-e`/`--enclave ENCLAVE` (parsed; the node refuses to start with it, having no SROS2). The logging switches rcl knows
//! (`--enable-/--disable-{rosout,stdout,external-lib}-logs`, `--log-config-file F`,
//! `--log-file-name N`) are accepted and ignored so launch files that pass them still start the
//! node. Anything else is an error.
//!
//! Precedence as in rcl: params files in order, then every `-p` in order; for name and
//! namespace remaps and topic remaps, the first matching rule wins.

use std::collections::BTreeMap;
use std::path::PathBuf;

use thiserror::Error;

use super::file::{ParamsFile, ParamsFileError, node_pattern_matches};
use super::names::{
    NameError, NameResolver, NodeIdentity, validate_namespace, validate_node_name,
    validate_topic_name,
};
use super::node::{ConfigError, NodeParams};
use super::value::{ParamValue, parse_yaml_scalar};

/// Starts a ROS section.
pub const ROS_ARGS: &str = "--ros-args";
/// Ends a ROS section.
pub const END_ROS_ARGS: &str = "--";

/// A `-p` override.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamOverride {
    /// `NODE` of `NODE:NAME:=VALUE`, matched like a params-file section key; `None`: every node.
    pub node: Option<String>,
    /// Dotted parameter name.
    pub name: String,
    /// The value, typed as YAML.
    pub value: ParamValue,
}

/// What a `-r` rule remaps.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Remap {
    /// A topic or service name, `FROM:=TO` (either may be relative or private).
    Name {
        /// Name to replace.
        from: String,
        /// Replacement.
        to: String,
    },
    /// `__node:=NAME` (or `__name:=NAME`): the node's name.
    NodeName(String),
    /// `__ns:=/NS`: the node's namespace.
    Namespace(String),
}

/// A `-r` rule.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RemapRule {
    /// `NODE` of `NODE:FROM:=TO`, compared with the node's name (as rcl does); `None`: every node.
    pub node: Option<String>,
    /// What is remapped.
    pub remap: Remap,
}

/// A log severity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum LogLevel {
    /// DEBUG.
    Debug,
    /// INFO.
    Info,
    /// WARN.
    Warn,
    /// ERROR.
    Error,
    /// FATAL.
    Fatal,
}

impl LogLevel {
    /// Parses `debug`, `INFO`, … (case-insensitive, as rcutils does).
    pub fn parse(s: &str) -> Option<Self> {
        match s.to_ascii_lowercase().as_str() {
            "debug" => Some(LogLevel::Debug),
            "info" => Some(LogLevel::Info),
            "warn" | "warning" => Some(LogLevel::Warn),
            "error" => Some(LogLevel::Error),
            "fatal" => Some(LogLevel::Fatal),
            _ => None,
        }
    }

    /// The matching `tracing` level (FATAL has none: it maps to ERROR).
    pub fn to_tracing(self) -> tracing::Level {
        match self {
            LogLevel::Debug => tracing::Level::DEBUG,
            LogLevel::Info => tracing::Level::INFO,
            LogLevel::Warn => tracing::Level::WARN,
            LogLevel::Error | LogLevel::Fatal => tracing::Level::ERROR,
        }
    }
}

/// A `--log-level` setting.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogLevelRule {
    /// `LOGGER` of `LOGGER:=LEVEL`; `None`: the default level.
    pub logger: Option<String>,
    /// The level.
    pub level: LogLevel,
}

/// Everything found in the ROS sections of a command line.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RosArgs {
    /// `--params-file` paths, in order.
    pub params_files: Vec<PathBuf>,
    /// `-p` overrides, in order.
    pub params: Vec<ParamOverride>,
    /// `-r` rules, in order.
    pub remaps: Vec<RemapRule>,
    /// `--log-level` settings, in order.
    pub log_levels: Vec<LogLevelRule>,
    /// `-e` / `--enclave` (SROS2; parsed so the node can refuse it by name).
    pub enclave: Option<String>,
    /// Accepted-and-ignored rcl flags, with their values, as given.
    pub ignored: Vec<String>,
}

/// A command line split into its ROS part and the rest.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ParsedArgs {
    /// The ROS sections, merged.
    pub ros: RosArgs,
    /// Every argument outside the ROS sections, `argv[0]` included, in order.
    pub user_args: Vec<String>,
}

/// A ROS section that cannot be parsed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RosArgsError {
    /// A flag rcl does not know.
    #[error(
        "unknown ROS argument `{0}` (supported: --params-file, -p/--param, -r/--remap, \
         --log-level, -e/--enclave; end the ROS arguments with `--`)"
    )]
    UnknownFlag(String),
    /// A flag at the end of the line without its value.
    #[error("ROS argument `{0}` needs a value")]
    MissingValue(String),
    /// A bad `-p` argument.
    #[error("bad parameter override `{arg}`: {reason}")]
    BadParam {
        /// The argument.
        arg: String,
        /// Why.
        reason: String,
    },
    /// A bad `-r` argument.
    #[error("bad remap rule `{arg}`: {reason}")]
    BadRemap {
        /// The argument.
        arg: String,
        /// Why.
        reason: String,
    },
    /// A bad `--log-level` argument.
    #[error("bad log level `{arg}`: expected [LOGGER:=]debug|info|warn|error|fatal")]
    BadLogLevel {
        /// The argument.
        arg: String,
    },
}

/// Where a parameter value came from, for messages.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ParamSource {
    /// A params file.
    File(PathBuf),
    /// A `-p` override.
    CommandLine,
}

/// The parameter values the command line gives one node, with where each came from.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ParamOverrides {
    /// Flat values; later sources already applied over earlier ones.
    pub values: BTreeMap<String, ParamValue>,
    /// The source of each value in `values`.
    pub sources: BTreeMap<String, ParamSource>,
}

/// The node's startup configuration cannot be made.
#[derive(Debug, Error)]
pub enum LoadError {
    /// A params file is unreadable or malformed.
    #[error(transparent)]
    File(#[from] ParamsFileError),
    /// Some values are unknown or invalid.
    #[error("{0}")]
    Config(#[from] ConfigError),
}

/// Splits `NODE:REST` where the node part is present (names and parameter names never hold `:`).
fn split_node(lhs: &str) -> (Option<&str>, &str) {
    match lhs.rsplit_once(':') {
        Some((node, rest)) => (Some(node), rest),
        None => (None, lhs),
    }
}

fn parse_param(arg: &str) -> Result<ParamOverride, RosArgsError> {
    let bad = |reason: &str| RosArgsError::BadParam {
        arg: arg.to_string(),
        reason: reason.to_string(),
    };
    let Some((lhs, value)) = arg.split_once(":=") else {
        return Err(bad("expected NAME:=VALUE"));
    };
    let (node, name) = split_node(lhs);
    if node.is_some_and(|n| {
        n.is_empty()
            || !n
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '/' | '*'))
    }) {
        return Err(bad("bad node name before ':'"));
    }
    // Parameter names are dotted tokens; `/` appears in `qos_overrides./tf.publisher.depth`.
    let name_ok = !name.is_empty()
        && !name.starts_with('.')
        && !name.ends_with('.')
        && !name.contains("..")
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '/'));
    if !name_ok {
        return Err(bad("parameter names are dotted tokens of A-Z a-z 0-9 _"));
    }
    let value = parse_yaml_scalar(value).map_err(|e| bad(&e.to_string()))?;
    Ok(ParamOverride {
        node: node.map(str::to_string),
        name: name.to_string(),
        value,
    })
}

fn parse_remap(arg: &str) -> Result<RemapRule, RosArgsError> {
    let bad = |reason: String| RosArgsError::BadRemap {
        arg: arg.to_string(),
        reason,
    };
    if arg.contains("://") {
        return Err(bad(
            "rostopic:// and rosservice:// prefixes are not supported; remap the name alone".into(),
        ));
    }
    let Some((lhs, to)) = arg.split_once(":=") else {
        return Err(bad("expected FROM:=TO".into()));
    };
    let (node, from) = split_node(lhs);
    if let Some(n) = node {
        validate_node_name(n).map_err(|e| bad(e.to_string()))?;
    }
    let remap = match from {
        "__node" | "__name" => {
            validate_node_name(to).map_err(|e| bad(e.to_string()))?;
            Remap::NodeName(to.to_string())
        }
        "__ns" => {
            validate_namespace(to).map_err(|e| bad(e.to_string()))?;
            Remap::Namespace(to.to_string())
        }
        _ => {
            validate_topic_name(from).map_err(|e| bad(e.to_string()))?;
            validate_topic_name(to).map_err(|e| bad(e.to_string()))?;
            Remap::Name {
                from: from.to_string(),
                to: to.to_string(),
            }
        }
    };
    Ok(RemapRule {
        node: node.map(str::to_string),
        remap,
    })
}

fn parse_log_level(arg: &str) -> Result<LogLevelRule, RosArgsError> {
    let (logger, level) = match arg.split_once(":=") {
        Some((logger, level)) if !logger.is_empty() => (Some(logger.to_string()), level),
        Some(_) => {
            return Err(RosArgsError::BadLogLevel {
                arg: arg.to_string(),
            });
        }
        None => (None, arg),
    };
    let level = LogLevel::parse(level).ok_or_else(|| RosArgsError::BadLogLevel {
        arg: arg.to_string(),
    })?;
    Ok(LogLevelRule { logger, level })
}

/// rcl logging flags that take no value, accepted and ignored.
const IGNORED_SWITCHES: &[&str] = &[
    "--enable-rosout-logs",
    "--disable-rosout-logs",
    "--enable-stdout-logs",
    "--disable-stdout-logs",
    "--enable-external-lib-logs",
    "--disable-external-lib-logs",
];
/// rcl logging flags that take a value, accepted and ignored.
const IGNORED_WITH_VALUE: &[&str] = &["--log-config-file", "--log-file-name"];

/// Splits `argv` (with `argv[0]`) into the ROS sections and the user's arguments.
pub fn parse_args<I, S>(argv: I) -> Result<ParsedArgs, RosArgsError>
where
    I: IntoIterator<Item = S>,
    S: Into<String>,
{
    let mut out = ParsedArgs::default();
    let mut args = argv.into_iter().map(Into::into);
    let mut in_ros = false;
    while let Some(arg) = args.next() {
        if !in_ros {
            if arg == ROS_ARGS {
                in_ros = true;
            } else {
                out.user_args.push(arg);
            }
            continue;
        }
        let mut value = |flag: &str| {
            args.next()
                .ok_or_else(|| RosArgsError::MissingValue(flag.into()))
        };
        let ros = &mut out.ros;
        match arg.as_str() {
            END_ROS_ARGS => in_ros = false,
            // A repeated `--ros-args` inside a section changes nothing.
            ROS_ARGS => {}
            "--params-file" => ros.params_files.push(PathBuf::from(value(&arg)?)),
            "-p" | "--param" => ros.params.push(parse_param(&value(&arg)?)?),
            "-r" | "--remap" => ros.remaps.push(parse_remap(&value(&arg)?)?),
            "--log-level" => ros.log_levels.push(parse_log_level(&value(&arg)?)?),
            "-e" | "--enclave" => ros.enclave = Some(value(&arg)?),
            flag if IGNORED_SWITCHES.contains(&flag) => ros.ignored.push(arg),
            flag if IGNORED_WITH_VALUE.contains(&flag) => {
                let v = value(&arg)?;
                ros.ignored.push(format!("{arg} {v}"));
            }
            _ => return Err(RosArgsError::UnknownFlag(arg)),
        }
    }
    Ok(out)
}

impl RosArgs {
    /// The node's name and namespace after `__node` / `__ns` rules (first match wins; a targeted
    /// rule matches the node's original name).
    pub fn identity(
        &self,
        default_name: &str,
        default_namespace: &str,
    ) -> Result<NodeIdentity, NameError> {
        let applies = |r: &&RemapRule| r.node.as_deref().is_none_or(|n| n == default_name);
        let name = self
            .remaps
            .iter()
            .filter(applies)
            .find_map(|r| match &r.remap {
                Remap::NodeName(n) => Some(n.as_str()),
                _ => None,
            })
            .unwrap_or(default_name);
        let namespace = self
            .remaps
            .iter()
            .filter(applies)
            .find_map(|r| match &r.remap {
                Remap::Namespace(ns) => Some(ns.as_str()),
                _ => None,
            })
            .unwrap_or(default_namespace);
        NodeIdentity::new(name, namespace)
    }

    /// A resolver for `node`'s topic names with the name rules that apply to it (untargeted,
    /// or targeted at its name after remapping).
    pub fn resolver(&self, node: &NodeIdentity) -> Result<NameResolver, NameError> {
        let rules = self.remaps.iter().filter_map(|r| match &r.remap {
            Remap::Name { from, to } if r.node.as_deref().is_none_or(|n| n == node.name) => {
                Some((from.as_str(), to.as_str()))
            }
            _ => None,
        });
        NameResolver::new(node.clone(), rules)
    }

    /// The parameter values for `node`: every params file in order, then every `-p` in order.
    pub fn param_overrides(&self, node: &NodeIdentity) -> Result<ParamOverrides, ParamsFileError> {
        let fqn = node.fqn();
        let mut out = ParamOverrides::default();
        for path in &self.params_files {
            let file = ParamsFile::load(path)?;
            for (k, v) in file.values_for(&fqn) {
                out.sources
                    .insert(k.clone(), ParamSource::File(path.clone()));
                out.values.insert(k, v);
            }
        }
        for p in &self.params {
            if p.node
                .as_deref()
                .is_none_or(|n| node_pattern_matches(n, &fqn))
            {
                out.values.insert(p.name.clone(), p.value.clone());
                out.sources.insert(p.name.clone(), ParamSource::CommandLine);
            }
        }
        Ok(out)
    }

    /// The node's validated configuration: defaults, then files, then `-p`.
    pub fn node_params(&self, node: &NodeIdentity) -> Result<NodeParams, LoadError> {
        let overrides = self.param_overrides(node)?;
        Ok(NodeParams::from_values(&overrides.values)?)
    }
}
