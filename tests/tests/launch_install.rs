//! The launch file run as `ros2 launch` runs it, without ROS: small stand-ins for the `launch`,
//! `launch_ros` and `ament_index_python` modules record what the launch file builds, and the
//! install tree is laid out as colcon (colcon-ros-cargo, through cargo-ament-build) lays it out
//! from `[package.metadata.ros] install_to_share` in `genmapping_node/Cargo.toml`. Installed,
//! the params file and the rviz config must be the package's share directory's (found through
//! the ament index); not installed, the source tree's.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::{Value, json};
use tests::{test_python, workspace_root};

const PACKAGE: &str = "genmapping_node";

/// `launch` and `launch_ros`: every class keeps the arguments it was built with.
const LAUNCH_STANDINS: &[(&str, &str)] = &[
    (
        "launch/__init__.py",
        r#"class Recorded:
    """Keeps the arguments it was built with."""

    def __init__(self, *args, **kwargs):
        self.args = list(args)
        self.kwargs = dict(kwargs)


class LaunchDescription(Recorded):
    pass
"#,
    ),
    (
        "launch/actions.py",
        "from launch import Recorded\n\n\nclass DeclareLaunchArgument(Recorded):\n    pass\n",
    ),
    (
        "launch/conditions.py",
        "from launch import Recorded\n\n\nclass IfCondition(Recorded):\n    pass\n",
    ),
    (
        "launch/substitutions.py",
        "from launch import Recorded\n\n\nclass LaunchConfiguration(Recorded):\n    pass\n",
    ),
    ("launch_ros/__init__.py", ""),
    (
        "launch_ros/actions.py",
        "from launch import Recorded\n\n\nclass Node(Recorded):\n    pass\n",
    ),
];

/// `ament_index_python`: the lookup ament_index_python does, the first prefix of
/// `AMENT_PREFIX_PATH` (existing ones only) holding the package's marker file.
const AMENT_STANDIN: &[(&str, &str)] = &[
    (
        "ament_index_python/__init__.py",
        "from ament_index_python.packages import (  # noqa: F401\n    PackageNotFoundError,\n    \
         get_package_prefix,\n    get_package_share_directory,\n)\n",
    ),
    (
        "ament_index_python/packages.py",
        r#"import os


class PackageNotFoundError(KeyError):
    pass


def get_search_paths():
    value = os.environ.get("AMENT_PREFIX_PATH")
    if not value:
        raise EnvironmentError("Environment variable 'AMENT_PREFIX_PATH' is not set or empty")
    return [p for p in value.split(os.pathsep) if p and os.path.exists(p)]


def get_package_prefix(package_name):
    for prefix in get_search_paths():
        marker = os.path.join(
            prefix, "share", "ament_index", "resource_index", "packages", package_name
        )
        if os.path.isfile(marker):
            return prefix
    raise PackageNotFoundError(
        "package '{}' not found, searching: {}".format(package_name, get_search_paths())
    )


def get_package_share_directory(package_name):
    return os.path.join(get_package_prefix(package_name), "share", package_name)
"#,
    ),
];

/// Loads the launch file by path as `ros2 launch` does and prints what
/// `generate_launch_description()` built, with where the stand-ins came from.
const DESCRIBE: &str = r#"import importlib.util
import json
import sys

import launch
from launch import Recorded


def plain(value):
    if isinstance(value, Recorded):
        return {
            "type": type(value).__name__,
            "args": plain(value.args),
            "kwargs": plain(value.kwargs),
        }
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    return value


spec = importlib.util.spec_from_file_location("launch_file", sys.argv[1])
module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)
ament = importlib.util.find_spec("ament_index_python")
print(
    json.dumps(
        {
            "launch_module": launch.__file__,
            "ament_module": ament.origin if ament else None,
            "description": plain(module.generate_launch_description()),
        }
    )
)
"#;

fn write_files(dir: &Path, files: &[(&str, &str)]) {
    for (rel, text) in files {
        let path = dir.join(rel);
        fs::create_dir_all(path.parent().unwrap()).unwrap();
        fs::write(&path, text).unwrap();
    }
}

/// Stand-in module folders under `dir`: (launch and launch_ros, ament_index_python, describe.py).
fn standins(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let (ros, ament) = (dir.join("ros"), dir.join("ament"));
    write_files(&ros, LAUNCH_STANDINS);
    write_files(&ament, AMENT_STANDIN);
    let describe = dir.join("describe.py");
    fs::write(&describe, DESCRIBE).unwrap();
    (ros, ament, describe)
}

struct Env<'a> {
    /// PYTHONPATH, and nothing else: no site-packages, so no real ROS module can answer.
    python_path: Vec<&'a Path>,
    /// AMENT_PREFIX_PATH; None leaves it unset.
    ament_prefix_path: Option<Vec<&'a Path>>,
}

/// What `generate_launch_description()` of `launch_file` built, under `env`.
fn describe(describe_py: &Path, launch_file: &Path, env: &Env<'_>) -> Value {
    let python = if test_python().exists() {
        test_python()
    } else {
        "python3".into()
    };
    let mut cmd = Command::new(&python);
    // -S: no site-packages (a sourced ROS install's modules must not stand in for ours);
    // -B: no __pycache__ beside the launch file.
    cmd.arg("-S")
        .arg("-B")
        .arg(describe_py)
        .arg(launch_file)
        .env(
            "PYTHONPATH",
            std::env::join_paths(&env.python_path).unwrap(),
        )
        .env_remove("AMENT_PREFIX_PATH")
        .env_remove("PYTHONHOME");
    if let Some(prefixes) = &env.ament_prefix_path {
        cmd.env("AMENT_PREFIX_PATH", std::env::join_paths(prefixes).unwrap());
    }
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", python.display()));
    assert!(
        out.status.success(),
        "{} under the stand-ins failed:\n{}",
        launch_file.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let got: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "describe.py output ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    });
    let launch_module = got["launch_module"].as_str().unwrap_or_default();
    assert!(
        env.python_path
            .iter()
            .any(|dir| Path::new(launch_module).starts_with(dir)),
        "`launch` came from {launch_module}, not the stand-ins"
    );
    got
}

/// The `install_to_share` entries of genmapping_node/Cargo.toml's `[package.metadata.ros]`.
fn install_to_share() -> Vec<String> {
    let path = workspace_root().join("genmapping_node/Cargo.toml");
    let manifest = fs::read_to_string(&path).unwrap();
    let section = manifest
        .split("\n[package.metadata.ros]\n")
        .nth(1)
        .expect("genmapping_node/Cargo.toml has a [package.metadata.ros] section");
    let section = section.split("\n[").next().unwrap();
    let list = section
        .split_once("install_to_share")
        .and_then(|(_, rest)| rest.split_once('['))
        .and_then(|(_, rest)| rest.split_once(']'))
        .map(|(list, _)| list)
        .expect("[package.metadata.ros] has install_to_share = [...]");
    let entries: Vec<String> = list
        .split(',')
        .map(str::trim)
        .filter(|e| !e.is_empty())
        .map(|e| {
            assert!(
                e.len() > 2 && e.starts_with('"') && e.ends_with('"') && !e.contains('#'),
                "install_to_share entry {e:?} is not a plain string"
            );
            e.trim_matches('"').to_string()
        })
        .collect();
    assert!(!entries.is_empty(), "install_to_share is empty");
    entries
}

/// Copies a file or folder into `dest_dir` under its own name, as cargo-ament-build does.
fn copy_into(src: &Path, dest_dir: &Path) {
    let dest = dest_dir.join(src.file_name().unwrap());
    if src.is_dir() {
        fs::create_dir_all(&dest).unwrap();
        for entry in fs::read_dir(src).unwrap() {
            copy_into(&entry.unwrap().path(), &dest);
        }
    } else {
        fs::copy(src, &dest)
            .unwrap_or_else(|e| panic!("{} -> {}: {e}", src.display(), dest.display()));
    }
}

/// Writes the ament index marker of `package` under `prefix`.
fn mark(prefix: &Path, package: &str) {
    let index = prefix.join("share/ament_index/resource_index/packages");
    fs::create_dir_all(&index).unwrap();
    fs::write(index.join(package), "").unwrap();
}

/// Installs genmapping_node's share files into `prefix` as colcon does; returns its share dir.
fn install(prefix: &Path) -> PathBuf {
    let package_dir = workspace_root().join(PACKAGE);
    let share = prefix.join("share").join(PACKAGE);
    fs::create_dir_all(&share).unwrap();
    mark(prefix, PACKAGE);
    copy_into(&package_dir.join("package.xml"), &share);
    for entry in install_to_share() {
        copy_into(&package_dir.join(&entry), &share);
    }
    share
}

fn canonical(path: &Path) -> PathBuf {
    fs::canonicalize(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Checks that the description is the node (and rviz2) with the usual arguments, and returns
/// the params file default and the rviz config it names, both existing files.
fn check_description(got: &Value) -> (PathBuf, PathBuf) {
    let mut description = got["description"].clone();
    let entities = &mut description["args"][0];
    let params = entities[0]["kwargs"]["default_value"].take();
    let rviz = entities[6]["kwargs"]["arguments"][1].take();
    let config = |name: &str| json!({"type": "LaunchConfiguration", "args": [name], "kwargs": {}});
    let argument = |name: &str, default: Value, description: &str| {
        json!({
            "type": "DeclareLaunchArgument",
            "args": [name],
            "kwargs": {"default_value": default, "description": description},
        })
    };
    let want = json!({
        "type": "LaunchDescription",
        "args": [[
            argument("params_file", Value::Null, "ROS 2 params file of the node"),
            argument("gps_topic", json!("/gps/fix"), "NavSatFix input topic"),
            argument("namespace", json!(""), "node namespace"),
            argument("use_sim_time", json!("false"), "follow /clock (bag replay)"),
            argument("rviz", json!("false"), "also start rviz2"),
            {
                "type": "Node",
                "args": [],
                "kwargs": {
                    "package": PACKAGE,
                    "executable": PACKAGE,
                    "name": PACKAGE,
                    "namespace": config("namespace"),
                    "output": "screen",
                    "parameters": [config("params_file"), {"use_sim_time": config("use_sim_time")}],
                    "remappings": [["/gps/fix", config("gps_topic")]],
                },
            },
            {
                "type": "Node",
                "args": [],
                "kwargs": {
                    "package": "rviz2",
                    "executable": "rviz2",
                    "name": "rviz2",
                    "arguments": ["-d", null],
                    "parameters": [{"use_sim_time": config("use_sim_time")}],
                    "condition": {"type": "IfCondition", "args": [config("rviz")], "kwargs": {}},
                },
            },
        ]],
        "kwargs": {},
    });
    assert_eq!(
        description, want,
        "the launch description changed beyond the two paths"
    );
    let path = |v: &Value, what: &str| {
        let p = PathBuf::from(
            v.as_str()
                .unwrap_or_else(|| panic!("{what} is not a string: {v}")),
        );
        assert!(p.is_file(), "{what} {} is not a file", p.display());
        canonical(&p)
    };
    (
        path(&params, "params_file default"),
        path(&rviz, "rviz config"),
    )
}

#[test]
fn installed_launch_file_takes_params_and_rviz_config_from_the_share_dir() {
    let tmp = tempfile::tempdir().unwrap();
    let (ros, ament, describe_py) = standins(&tmp.path().join("py"));
    // The first existing prefix with the package's marker wins: one without it before the
    // install, one with an older genmapping_node after it.
    let missing = tmp.path().join("missing");
    let other = tmp.path().join("other");
    mark(&other, "rviz2");
    let prefix = tmp.path().join("install");
    let share = install(&prefix);
    let later = tmp.path().join("later");
    mark(&later, PACKAGE);
    let later_share = later.join("share").join(PACKAGE);
    fs::create_dir_all(later_share.join("params")).unwrap();
    fs::write(later_share.join("params/genmapping.yaml"), "{}\n").unwrap();
    fs::write(later_share.join("genmapping.rviz"), "{}\n").unwrap();

    let installed_launch = share.join("genmapping.launch.py");
    assert!(
        installed_launch.is_file(),
        "install_to_share does not install the launch file at {}",
        installed_launch.display()
    );
    // A bringup package's copy of the launch file: it too must find genmapping_node's files.
    let bringup = tmp.path().join("bringup/share/my_bringup/launch");
    fs::create_dir_all(&bringup).unwrap();
    copy_into(&installed_launch, &bringup);

    let env = Env {
        python_path: vec![ros.as_path(), ament.as_path()],
        ament_prefix_path: Some(vec![
            missing.as_path(),
            other.as_path(),
            prefix.as_path(),
            later.as_path(),
        ]),
    };
    let want_params = canonical(&share.join("params/genmapping.yaml"));
    let want_rviz = canonical(&share.join("genmapping.rviz"));
    for launch_file in [installed_launch, bringup.join("genmapping.launch.py")] {
        let got = describe(&describe_py, &launch_file, &env);
        let (params, rviz) = check_description(&got);
        assert_eq!(
            params,
            want_params,
            "params_file default from {}",
            launch_file.display()
        );
        assert_eq!(
            rviz,
            want_rviz,
            "rviz config from {}",
            launch_file.display()
        );
    }
    assert_eq!(
        fs::read(&want_params).unwrap(),
        fs::read(workspace_root().join("params/genmapping.yaml")).unwrap(),
        "the installed params file is not the shipped one"
    );
}

#[test]
fn not_installed_the_launch_file_takes_them_from_the_source_tree() {
    let tmp = tempfile::tempdir().unwrap();
    let (ros, ament, describe_py) = standins(&tmp.path().join("py"));
    // Another package only.
    let other = tmp.path().join("other");
    mark(&other, "rviz2");
    // genmapping_node in the index, but its share dir lacks the files.
    let bare = tmp.path().join("bare");
    mark(&bare, PACKAGE);
    fs::create_dir_all(bare.join("share").join(PACKAGE)).unwrap();

    let root = workspace_root();
    let launch_file = root.join("launch_scripts/genmapping.launch.py");
    let want_params = canonical(&root.join("params/genmapping.yaml"));
    let want_rviz = canonical(&root.join("launch_scripts/genmapping.rviz"));
    let cases = [
        (
            "no ament_index_python",
            Env {
                python_path: vec![ros.as_path()],
                ament_prefix_path: Some(vec![bare.as_path()]),
            },
        ),
        (
            "AMENT_PREFIX_PATH unset",
            Env {
                python_path: vec![ros.as_path(), ament.as_path()],
                ament_prefix_path: None,
            },
        ),
        (
            "package not in the index",
            Env {
                python_path: vec![ros.as_path(), ament.as_path()],
                ament_prefix_path: Some(vec![other.as_path()]),
            },
        ),
        (
            "share dir without the files",
            Env {
                python_path: vec![ros.as_path(), ament.as_path()],
                ament_prefix_path: Some(vec![other.as_path(), bare.as_path()]),
            },
        ),
    ];
    for (case, env) in &cases {
        let got = describe(&describe_py, &launch_file, env);
        assert_eq!(
            got["ament_module"].is_null(),
            !env.python_path.contains(&ament.as_path()),
            "{case}: ament_index_python importable is not as set up ({})",
            got["ament_module"]
        );
        let (params, rviz) = check_description(&got);
        assert_eq!(params, want_params, "{case}: params_file default");
        assert_eq!(rviz, want_rviz, "{case}: rviz config");
    }
}
