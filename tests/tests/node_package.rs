//! The node's ROS packaging, which cannot be run here: package.xml valid against the format 3
//! schema, the launch file compiles, the rviz config parses and shows the node's topics with
//! the right durability, the shell launchers parse, and the README's tables are the code's.

use std::fs;
use std::process::Command;

use genmapping::frontend::topics::{Direction, all_topics};
use genmapping::params::NodeParams;
use tests::{fixtures_dir, test_python, workspace_root};

fn read(rel: &str) -> String {
    let path = workspace_root().join(rel);
    fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn node_package_xml_is_valid_format_3() {
    let xsd = fixtures_dir().join("xsd/package_format3.xsd");
    let xml = workspace_root().join("genmapping_node/package.xml");
    let run = Command::new("xmllint")
        .arg("--noout")
        .arg("--schema")
        .arg(&xsd)
        .arg(&xml)
        .output()
        .unwrap_or_else(|e| panic!("cannot run xmllint ({e}): tests/setup.sh installs it"));
    assert!(
        run.status.success(),
        "genmapping_node/package.xml does not validate:\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let text = read("genmapping_node/package.xml");
    assert!(text.contains("<name>genmapping_node</name>"));
    assert!(text.contains(&format!("<version>{}</version>", env!("CARGO_PKG_VERSION"))));
    assert!(text.contains("<depend>genmapping_msgs</depend>"));
    assert!(text.contains("<build_type>ament_cargo</build_type>"));
}

#[test]
fn launch_file_compiles_and_names_the_node() {
    let python = if test_python().exists() {
        test_python()
    } else {
        "python3".into()
    };
    let launch = workspace_root().join("launch_scripts/genmapping.launch.py");
    let out = Command::new(&python)
        .args([
            "-c",
            "import sys; compile(open(sys.argv[1]).read(), sys.argv[1], 'exec')",
        ])
        .arg(&launch)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", python.display()));
    assert!(
        out.status.success(),
        "{} does not compile:\n{}",
        launch.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let text = read("launch_scripts/genmapping.launch.py");
    for needle in [
        "executable=\"genmapping_node\"",
        "\"params\", \"genmapping.yaml\"",
        "remappings=",
        "genmapping.rviz",
    ] {
        assert!(text.contains(needle), "launch file lacks {needle}");
    }
}

#[test]
fn rviz_config_parses_and_shows_the_node_topics_transient_local() {
    let text = read("launch_scripts/genmapping.rviz");
    let doc: serde_yaml::Value = serde_yaml::from_str(&text).expect("rviz config is YAML");
    let displays = doc["Visualization Manager"]["Displays"]
        .as_sequence()
        .expect("displays");
    let topic_of = |class: &str| -> Vec<(String, String)> {
        displays
            .iter()
            .filter(|d| d["Class"].as_str() == Some(class))
            .map(|d| {
                (
                    d["Topic"]["Value"].as_str().unwrap_or_default().to_string(),
                    d["Topic"]["Durability Policy"]
                        .as_str()
                        .unwrap_or_default()
                        .to_string(),
                )
            })
            .collect()
    };
    let maps = topic_of("rviz_default_plugins/Map");
    for topic in [
        "map/divider",
        "map/ped_crossing",
        "map/boundary",
        "debug/osm_prior",
    ] {
        let want = (
            format!("/genmapping_node/{topic}"),
            "Transient Local".to_string(),
        );
        assert!(maps.contains(&want), "{want:?} not in {maps:?}");
    }
    assert_eq!(
        topic_of("rviz_default_plugins/MarkerArray"),
        [(
            "/genmapping_node/map/markers".into(),
            "Transient Local".into()
        )]
    );
    assert_eq!(
        topic_of("rviz_default_plugins/Image"),
        [(
            "/genmapping_node/debug/ipm".into(),
            "Transient Local".into()
        )]
    );
    assert_eq!(
        doc["Visualization Manager"]["Global Options"]["Fixed Frame"].as_str(),
        Some("base_link")
    );
}

#[test]
fn shell_launchers_parse() {
    for script in ["launch_scripts/run_node.sh", "launch_scripts/replay.sh"] {
        let path = workspace_root().join(script);
        let out = Command::new("bash").arg("-n").arg(&path).output().unwrap();
        assert!(
            out.status.success(),
            "{script}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let mode = {
            use std::os::unix::fs::PermissionsExt;
            fs::metadata(&path).unwrap().permissions().mode()
        };
        assert!(mode & 0o111 != 0, "{script} is not executable");
    }
}

/// The README's "Node" section as the code gives it, for pasting when it changes.
fn node_tables() -> (Vec<String>, Vec<String>) {
    let topics = all_topics()
        .iter()
        .map(|t| {
            format!(
                "| `{}` | `{}` | {} | {} | {} |",
                t.name,
                t.ros_type,
                match t.direction {
                    Direction::In => "in",
                    Direction::Out => "out",
                },
                t.qos.describe(),
                t.meaning
            )
        })
        .collect();
    let params = NodeParams::descriptors()
        .iter()
        .map(|d| {
            format!(
                "| `{}` | {} | `{}` | {} |",
                d.name, d.ty, d.default, d.description
            )
        })
        .collect();
    (topics, params)
}

#[test]
fn readme_node_tables_are_the_code() {
    let readme = read("README.md");
    let section = readme
        .split("\n## Node\n")
        .nth(1)
        .expect("README has a `## Node` section");
    let section = section.split("\n## ").next().unwrap_or(section);
    let (topics, params) = node_tables();
    let missing: Vec<&String> = topics
        .iter()
        .chain(&params)
        .filter(|row| !section.contains(row.as_str()))
        .collect();
    assert!(
        missing.is_empty(),
        "README `## Node` lacks rows {missing:#?}\nthe tables are:\n{}\n\n{}",
        topics.join("\n"),
        params.join("\n")
    );
    // No stale rows either: every table row of the section is one of the code's.
    for line in section.lines().filter(|l| l.starts_with("| `")) {
        assert!(
            topics.iter().chain(&params).any(|r| r == line),
            "README row is not the code's: {line}"
        );
    }
}
