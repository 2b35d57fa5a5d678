//! `.msg` definitions ↔ Rust types: field names, order and types, and constants.
//!
//! Standard messages are checked against the field lists of the independent `rosbags`
//! package (dumped into `tests/fixtures/msg_defs`), the package's own against `msg/*.msg`.

use std::collections::BTreeSet;
use std::fs;
use std::path::PathBuf;

use genmapping_msgs::diagnostic_msgs::DiagnosticStatus;
use genmapping_msgs::genmapping::MapElement;
use genmapping_msgs::sensor_msgs::{NavSatFix, NavSatStatus};
use genmapping_msgs::visualization_msgs::Marker;
use tests::msgdef::{self, MsgDef, rust_side_type};
use tests::registry::{MessageEntry, all_messages};
use tests::{fixtures_dir, workspace_root};

const OWN_PACKAGE: &str = "genmapping_msgs";

fn msg_path(entry: &MessageEntry) -> PathBuf {
    if entry.package() == OWN_PACKAGE {
        workspace_root()
            .join("genmapping_msgs/msg")
            .join(format!("{}.msg", entry.name()))
    } else {
        fixtures_dir()
            .join("msg_defs")
            .join(format!("{}.msg", entry.stem()))
    }
}

fn msg_def(entry: &MessageEntry) -> MsgDef {
    let path = msg_path(entry);
    let text = fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    msgdef::parse(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn rust_fields_follow_the_msg_definitions() {
    let mut failures = Vec::new();
    for entry in all_messages() {
        let json_path = fixtures_dir()
            .join("cdr")
            .join(format!("{}.json", entry.stem()));
        let json = fs::read_to_string(&json_path).unwrap();
        // The fixture values have non-empty sequences, so element types are visible.
        let shape = (entry.shape_of_json)(&json).unwrap();
        let rust: Vec<(String, String)> = shape.field_list();
        let msg: Vec<(String, String)> = msg_def(&entry)
            .fields
            .iter()
            .map(|f| (f.name.clone(), rust_side_type(&f.ty)))
            .collect();
        assert!(!msg.is_empty(), "{}: no fields parsed", entry.type_name);
        if shape.type_text() != entry.name() {
            failures.push(format!(
                "{}: Rust struct is named {}",
                entry.type_name,
                shape.type_text()
            ));
        }
        if rust != msg {
            failures.push(format!(
                "{} ({}):\n  .msg: {msg:?}\n  Rust: {rust:?}",
                entry.type_name,
                msg_path(&entry).display()
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn every_msg_file_has_a_rust_type() {
    let types: BTreeSet<String> = all_messages()
        .iter()
        .filter(|e| e.package() == OWN_PACKAGE)
        .map(|e| e.name().to_string())
        .collect();
    let files: BTreeSet<String> = fs::read_dir(workspace_root().join("genmapping_msgs/msg"))
        .unwrap()
        .map(|f| f.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "msg"))
        .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(files, types);
    assert_eq!(files.len(), 3);
}

#[test]
fn nested_types_are_all_implemented() {
    // Every message type a definition refers to must itself be checked here.
    let known: BTreeSet<String> = all_messages()
        .iter()
        .map(|e| e.name().to_string())
        .collect();
    for entry in all_messages() {
        for field in msg_def(&entry).fields {
            let base = rust_side_type(&field.ty);
            let base = base.split('[').next().unwrap().to_string();
            let primitive = base.chars().next().is_some_and(|c| c.is_ascii_lowercase());
            assert!(
                primitive || known.contains(&base),
                "{}.{} has type {base}, which has no Rust entry",
                entry.type_name,
                field.name
            );
        }
    }
}

/// A message type, one of its constants, and the constant's value on the Rust side.
type RustConstant = (&'static str, &'static str, i64);

/// The Rust values of `NavSatStatus`'s and `NavSatFix`'s constants.
fn nav_sat_constants() -> Vec<RustConstant> {
    vec![
        (
            "sensor_msgs/msg/NavSatStatus",
            "STATUS_UNKNOWN",
            NavSatStatus::STATUS_UNKNOWN.into(),
        ),
        (
            "sensor_msgs/msg/NavSatStatus",
            "STATUS_NO_FIX",
            NavSatStatus::STATUS_NO_FIX.into(),
        ),
        (
            "sensor_msgs/msg/NavSatStatus",
            "STATUS_FIX",
            NavSatStatus::STATUS_FIX.into(),
        ),
        (
            "sensor_msgs/msg/NavSatStatus",
            "STATUS_SBAS_FIX",
            NavSatStatus::STATUS_SBAS_FIX.into(),
        ),
        (
            "sensor_msgs/msg/NavSatStatus",
            "STATUS_GBAS_FIX",
            NavSatStatus::STATUS_GBAS_FIX.into(),
        ),
        (
            "sensor_msgs/msg/NavSatStatus",
            "SERVICE_UNKNOWN",
            NavSatStatus::SERVICE_UNKNOWN.into(),
        ),
        (
            "sensor_msgs/msg/NavSatStatus",
            "SERVICE_GPS",
            NavSatStatus::SERVICE_GPS.into(),
        ),
        (
            "sensor_msgs/msg/NavSatStatus",
            "SERVICE_GLONASS",
            NavSatStatus::SERVICE_GLONASS.into(),
        ),
        (
            "sensor_msgs/msg/NavSatStatus",
            "SERVICE_COMPASS",
            NavSatStatus::SERVICE_COMPASS.into(),
        ),
        (
            "sensor_msgs/msg/NavSatStatus",
            "SERVICE_GALILEO",
            NavSatStatus::SERVICE_GALILEO.into(),
        ),
        (
            "sensor_msgs/msg/NavSatFix",
            "COVARIANCE_TYPE_UNKNOWN",
            NavSatFix::COVARIANCE_TYPE_UNKNOWN.into(),
        ),
        (
            "sensor_msgs/msg/NavSatFix",
            "COVARIANCE_TYPE_APPROXIMATED",
            NavSatFix::COVARIANCE_TYPE_APPROXIMATED.into(),
        ),
        (
            "sensor_msgs/msg/NavSatFix",
            "COVARIANCE_TYPE_DIAGONAL_KNOWN",
            NavSatFix::COVARIANCE_TYPE_DIAGONAL_KNOWN.into(),
        ),
        (
            "sensor_msgs/msg/NavSatFix",
            "COVARIANCE_TYPE_KNOWN",
            NavSatFix::COVARIANCE_TYPE_KNOWN.into(),
        ),
    ]
}

/// The Rust values of `Marker`'s constants.
fn marker_constants() -> Vec<RustConstant> {
    vec![
        (
            "visualization_msgs/msg/Marker",
            "ARROW",
            Marker::ARROW.into(),
        ),
        ("visualization_msgs/msg/Marker", "CUBE", Marker::CUBE.into()),
        (
            "visualization_msgs/msg/Marker",
            "SPHERE",
            Marker::SPHERE.into(),
        ),
        (
            "visualization_msgs/msg/Marker",
            "CYLINDER",
            Marker::CYLINDER.into(),
        ),
        (
            "visualization_msgs/msg/Marker",
            "LINE_STRIP",
            Marker::LINE_STRIP.into(),
        ),
        (
            "visualization_msgs/msg/Marker",
            "LINE_LIST",
            Marker::LINE_LIST.into(),
        ),
        (
            "visualization_msgs/msg/Marker",
            "CUBE_LIST",
            Marker::CUBE_LIST.into(),
        ),
        (
            "visualization_msgs/msg/Marker",
            "SPHERE_LIST",
            Marker::SPHERE_LIST.into(),
        ),
        (
            "visualization_msgs/msg/Marker",
            "POINTS",
            Marker::POINTS.into(),
        ),
        (
            "visualization_msgs/msg/Marker",
            "TEXT_VIEW_FACING",
            Marker::TEXT_VIEW_FACING.into(),
        ),
        (
            "visualization_msgs/msg/Marker",
            "MESH_RESOURCE",
            Marker::MESH_RESOURCE.into(),
        ),
        (
            "visualization_msgs/msg/Marker",
            "TRIANGLE_LIST",
            Marker::TRIANGLE_LIST.into(),
        ),
        (
            "visualization_msgs/msg/Marker",
            "ARROW_STRIP",
            Marker::ARROW_STRIP.into(),
        ),
        ("visualization_msgs/msg/Marker", "ADD", Marker::ADD.into()),
        (
            "visualization_msgs/msg/Marker",
            "MODIFY",
            Marker::MODIFY.into(),
        ),
        (
            "visualization_msgs/msg/Marker",
            "DELETE",
            Marker::DELETE.into(),
        ),
        (
            "visualization_msgs/msg/Marker",
            "DELETEALL",
            Marker::DELETEALL.into(),
        ),
    ]
}

/// The Rust values of `DiagnosticStatus`'s and `MapElement`'s constants.
fn diagnostic_and_map_element_constants() -> Vec<RustConstant> {
    vec![
        (
            "diagnostic_msgs/msg/DiagnosticStatus",
            "OK",
            DiagnosticStatus::OK.into(),
        ),
        (
            "diagnostic_msgs/msg/DiagnosticStatus",
            "WARN",
            DiagnosticStatus::WARN.into(),
        ),
        (
            "diagnostic_msgs/msg/DiagnosticStatus",
            "ERROR",
            DiagnosticStatus::ERROR.into(),
        ),
        (
            "diagnostic_msgs/msg/DiagnosticStatus",
            "STALE",
            DiagnosticStatus::STALE.into(),
        ),
        (
            "genmapping_msgs/msg/MapElement",
            "DIVIDER",
            MapElement::DIVIDER.into(),
        ),
        (
            "genmapping_msgs/msg/MapElement",
            "PED_CROSSING",
            MapElement::PED_CROSSING.into(),
        ),
        (
            "genmapping_msgs/msg/MapElement",
            "BOUNDARY",
            MapElement::BOUNDARY.into(),
        ),
    ]
}

#[test]
fn constants_match_the_msg_definitions() {
    // (type, constant, Rust value): every constant of every definition must be listed here.
    let mut rust = nav_sat_constants();
    rust.extend(marker_constants());
    rust.extend(diagnostic_and_map_element_constants());
    let mut from_msg = Vec::new();
    for entry in all_messages() {
        for c in msg_def(&entry).constants {
            let value: i64 = c
                .value
                .parse()
                .unwrap_or_else(|_| panic!("{}.{} = {:?}", entry.type_name, c.name, c.value));
            from_msg.push((entry.type_name, c.name, value));
        }
    }
    let mut rust: Vec<(&str, String, i64)> = rust
        .into_iter()
        .map(|(t, n, v)| (t, n.to_string(), v))
        .collect();
    rust.sort();
    from_msg.sort();
    assert_eq!(rust, from_msg);
}

#[test]
fn own_msg_fields_are_all_commented() {
    // Users of the C++/Python interfaces only see the .msg: each field says what it means.
    for name in ["MapElement", "MapElementArray", "Timing"] {
        let path = workspace_root().join(format!("genmapping_msgs/msg/{name}.msg"));
        let text = fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().map(str::trim).collect();
        for (i, line) in lines.iter().enumerate() {
            let is_field = !line.is_empty() && !line.starts_with('#') && !line.contains('=');
            if is_field {
                assert!(
                    i > 0 && lines[i - 1].starts_with('#'),
                    "{name}.msg: field `{line}` has no comment above it"
                );
            }
        }
    }
}
