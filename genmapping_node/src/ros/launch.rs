//! Start-up of the node from its command line: `--ros-args` → identity, parameters and
//! remaps, `ROS_DOMAIN_ID`, the OSM prior and the model → [`node::run`]. The `genmapping_node`
//! binary is this function and a logger.

use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use thiserror::Error;

use super::dds::{self, DdsError};
use super::node::{self, NodeError, NodeSetup};
use crate::frontend::ingest::WorkerStatus;
use crate::grid::GridError;
use crate::osm::overpass::OverpassConfig;
use crate::osm::{OsmPrior, OsmPriorConfig, PriorSource, TileManager, TileSourceConfig};
use crate::params::{
    LoadError, LogLevel, NODE_NAME, NameError, NodeParams, ParsedArgs, RosArgsError, parse_args,
};
use crate::pipeline::{Pipeline, PipelineConfig, PipelineError};
use crate::vectorize::VectorizeConfig;

/// Usage text of the node binary.
pub const USAGE: &str = "usage: genmapping_node [--help] [--version] --ros-args \
[--params-file FILE] [-p NAME:=VALUE]... [-r FROM:=TO]... [--log-level LEVEL]
Parameters and arguments: params/README.md; topics: README.md, section Node.";

/// Why the node could not start (or stopped with an error).
#[derive(Debug, Error)]
pub enum LaunchError {
    /// Bad `--ros-args`.
    #[error(transparent)]
    Args(#[from] RosArgsError),
    /// An argument outside `--ros-args` the node does not take.
    #[error("unknown argument {0:?}\n{USAGE}")]
    UnknownArgument(String),
    /// A bad node name, namespace or remap.
    #[error(transparent)]
    Name(#[from] NameError),
    /// Bad parameters or params files.
    #[error(transparent)]
    Params(#[from] LoadError),
    /// Bad grid parameters.
    #[error(transparent)]
    Grid(#[from] GridError),
    /// Bad `ROS_DOMAIN_ID` or interfaces.
    #[error(transparent)]
    Dds(#[from] DdsError),
    /// The model could not be loaded.
    #[error("loading the model: {0}")]
    Model(#[from] PipelineError),
    /// The node failed.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// SROS2 security was asked for (`--enclave`, `ROS_SECURITY_ENABLE=true`).
    #[error(
        "{0}: SROS2 security is not supported (ros2-client speaks plain DDS), and a node asked \
         to run secured must not run unsecured; start it without, on a network you trust"
    )]
    Security(String),
}

/// What the command line asks for.
#[derive(Debug)]
pub enum Request {
    /// Print this and exit.
    Print(String),
    /// Run the node with these arguments.
    Run(Box<ParsedArgs>),
}

/// Parses the command line (`argv[0]` first).
pub fn parse(argv: impl IntoIterator<Item = String>) -> Result<Request, LaunchError> {
    parse_with_env(argv, std::env::var("ROS_SECURITY_ENABLE").ok().as_deref())
}

/// [`parse`] with the value of `ROS_SECURITY_ENABLE` given.
pub fn parse_with_env(
    argv: impl IntoIterator<Item = String>,
    security_enable: Option<&str>,
) -> Result<Request, LaunchError> {
    let parsed = parse_args(argv)?;
    if let Some(e) = &parsed.ros.enclave {
        return Err(LaunchError::Security(format!("--enclave {e}")));
    }
    if security_enable.is_some_and(|v| v.trim().eq_ignore_ascii_case("true")) {
        return Err(LaunchError::Security("ROS_SECURITY_ENABLE=true".into()));
    }
    if let Some(a) = parsed.user_args.get(1) {
        return match a.as_str() {
            "-h" | "--help" => Ok(Request::Print(USAGE.to_string())),
            "-V" | "--version" => Ok(Request::Print(format!(
                "genmapping_node {}",
                env!("CARGO_PKG_VERSION")
            ))),
            other => Err(LaunchError::UnknownArgument(other.to_string())),
        };
    }
    Ok(Request::Run(Box::new(parsed)))
}

/// The default log level of the arguments (`--log-level LEVEL` without a logger).
pub fn log_level(args: &ParsedArgs) -> LogLevel {
    args.ros
        .log_levels
        .iter()
        .rev()
        .find(|l| l.logger.is_none())
        .map_or(LogLevel::Info, |l| l.level)
}

/// The tile sources the `osm.*` parameters describe (extract, tile folder, cache, Overpass).
pub fn tile_sources(params: &NodeParams) -> TileSourceConfig {
    let o = &params.osm;
    let timeout = Duration::try_from_secs_f64(o.timeout).unwrap_or(Duration::from_secs(30));
    TileSourceConfig {
        zoom: o.zoom,
        extract: o.map_file.clone(),
        tile_dir: o.tiles_dir.clone(),
        cache_dir: o.cache_dir.clone(),
        online: o.overpass_url.as_ref().map(|url| OverpassConfig {
            timeout,
            allow_plain_http: o.allow_http,
            ..OverpassConfig::new(url.clone())
        }),
        lookahead_m: o.prefetch_ahead,
        ..TileSourceConfig::default()
    }
}

/// The OSM prior of the parameters; a source that cannot be set up degrades to no prior, said
/// so. `wait` bounds how long a frame waits for its tiles (`None`: never, as the node).
pub fn load_osm(
    params: &NodeParams,
    status: &mut WorkerStatus,
    wait: Option<Duration>,
) -> Option<PriorSource> {
    let config = OsmPriorConfig {
        highways: params.osm.highways.clone(),
        thickness_cells: params.osm.thickness_cells,
    };
    let loaded = if params.osm.uses_tiles() {
        TileManager::new(tile_sources(params), config)
            .map(|m| {
                let m = Arc::new(m);
                tracing::info!(
                    "OSM prior from tiles: {}",
                    m.sources()
                        .iter()
                        .map(|s| format!("{} {}", s.kind.as_str(), s.location))
                        .collect::<Vec<_>>()
                        .join(", then ")
                );
                status.tiles = Some(Arc::clone(&m));
                PriorSource::Tiles { manager: m, wait }
            })
            .map_err(|e| e.to_string())
    } else {
        let path = params.osm.map_file.as_ref()?;
        OsmPrior::load(path, &config)
            .map(|p| {
                tracing::info!(
                    "OSM prior: {} ways from {}",
                    p.map().ways().len(),
                    path.display()
                );
                PriorSource::from(p)
            })
            .map_err(|e| e.to_string())
    };
    match loaded {
        Ok(p) => {
            status.osm_loaded = true;
            Some(p)
        }
        Err(e) => {
            tracing::warn!("OSM prior off: {e}");
            status.osm_error = Some(e);
            None
        }
    }
}

/// The pipeline the parameters describe (grid, OSM prior, model), and the worker status that
/// says which model and prior it has. Frames never wait for tiles (the live node).
pub fn pipeline_for(params: &NodeParams) -> Result<(Pipeline, WorkerStatus), LaunchError> {
    pipeline_waiting(params, None)
}

/// [`pipeline_for`] whose frames wait up to `wait` for the tiles of their patch (replay).
pub fn pipeline_waiting(
    params: &NodeParams,
    wait: Option<Duration>,
) -> Result<(Pipeline, WorkerStatus), LaunchError> {
    let grid = params.grid.bev_grid()?;
    let mut status = WorkerStatus::default();
    let osm = load_osm(params, &mut status, wait);
    let pipeline = Pipeline::load(
        &params.model,
        grid,
        params.ipm.plane_height,
        PipelineConfig {
            osm,
            vectorize: VectorizeConfig::default(),
        },
    )?;
    status.model = format!(
        "{} ({})",
        params.model.config.as_str(),
        params
            .model
            .weights
            .as_ref()
            .map_or("embedded weights".into(), |w| w.display().to_string())
    );
    Ok((pipeline, status))
}

/// Runs the node of these arguments until SIGINT or SIGTERM.
pub fn run(args: &ParsedArgs) -> Result<(), LaunchError> {
    let identity = args.ros.identity(NODE_NAME, "/")?;
    let params = args.ros.node_params(&identity)?;
    let resolver = args.ros.resolver(&identity)?;
    let domain_id = dds::domain_id(std::env::var("ROS_DOMAIN_ID").ok().as_deref())?;
    let (pipeline, status) = pipeline_for(&params)?;
    node::run(
        NodeSetup {
            identity,
            resolver,
            params,
            domain_id,
        },
        pipeline,
        status,
    )?;
    Ok(())
}

/// The node binary: parse, log, run; the exit status says how it ended.
pub fn main_with(argv: impl IntoIterator<Item = String>) -> ExitCode {
    let args = match parse(argv) {
        Ok(Request::Print(text)) => {
            println!("{text}");
            return ExitCode::SUCCESS;
        }
        Ok(Request::Run(args)) => args,
        Err(e) => {
            eprintln!("genmapping_node: {e}");
            return ExitCode::FAILURE;
        }
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        // rustdds is chatty at info; its warnings still show.
        tracing_subscriber::EnvFilter::new(format!(
            "{},rustdds=warn,ros2_client=warn,ros2_client::rosout=off",
            log_level(&args).to_tracing()
        ))
    });
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .init();
    if !crate::allocator::keep_freed_memory() {
        tracing::debug!("allocator thresholds not set: freed memory goes back to the kernel");
    }
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e}");
            eprintln!("genmapping_node: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn argv(extra: &[&str]) -> Vec<String> {
        std::iter::once("genmapping_node")
            .chain(extra.iter().copied())
            .map(String::from)
            .collect()
    }

    #[test]
    fn sros2_is_refused_by_name_rather_than_ignored() {
        for args in [
            &["--ros-args", "--enclave", "/cars/a"][..],
            &["--ros-args", "-e", "/cars/a"][..],
        ] {
            let e = parse_with_env(argv(args), None).unwrap_err();
            let text = e.to_string();
            assert!(
                text.contains("--enclave /cars/a") && text.contains("SROS2"),
                "{text}"
            );
        }
        let e = parse_with_env(argv(&["--ros-args"]), Some("true")).unwrap_err();
        assert!(e.to_string().contains("ROS_SECURITY_ENABLE=true"), "{e}");
        // Security off (or unset) starts as always.
        for env in [None, Some("false")] {
            assert!(matches!(
                parse_with_env(argv(&["--ros-args", "-p", "sync.slop:=0.2"]), env),
                Ok(Request::Run(_))
            ));
        }
    }
}
