//! The ROS side of genmapping_msgs, which cannot be colcon-built here: package.xml valid
//! against the package format 3 schema, CMakeLists.txt consistent with it and with msg/.

use std::collections::BTreeSet;
use std::fs;
use std::path::PathBuf;
use std::process::Command;

use tests::{fixtures_dir, workspace_root};

fn package_dir() -> PathBuf {
    workspace_root().join("genmapping_msgs")
}

fn read(name: &str) -> String {
    let path = package_dir().join(name);
    fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The texts of every `<tag>…</tag>` element (package.xml has no nesting of these).
fn elements(xml: &str, tag: &str) -> Vec<String> {
    let open = format!("<{tag}>");
    let close = format!("</{tag}>");
    xml.split(&open)
        .skip(1)
        .filter_map(|rest| {
            rest.split_once(&close)
                .map(|(text, _)| text.trim().to_string())
        })
        .collect()
}

#[test]
fn package_xml_is_valid_format_3() {
    let xsd = fixtures_dir().join("xsd/package_format3.xsd");
    let xml = package_dir().join("package.xml");
    let run = Command::new("xmllint")
        .arg("--noout")
        .arg("--schema")
        .arg(&xsd)
        .arg(&xml)
        .output();
    let run = match run {
        Ok(run) => run,
        Err(e) => panic!(
            "cannot run xmllint ({e}): install Debian package libxml2-utils (tests/setup.sh does)"
        ),
    };
    assert!(
        run.status.success(),
        "package.xml does not validate against package_format3.xsd:\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
}

#[test]
fn package_xml_declares_an_interface_package() {
    let xml = read("package.xml");
    assert!(xml.contains(r#"<package format="3">"#));
    assert_eq!(elements(&xml, "name"), ["genmapping_msgs"]);
    assert_eq!(
        elements(&xml, "buildtool_depend"),
        ["ament_cmake", "rosidl_default_generators"]
    );
    assert_eq!(elements(&xml, "depend"), ["std_msgs", "geometry_msgs"]);
    assert_eq!(elements(&xml, "exec_depend"), ["rosidl_default_runtime"]);
    assert_eq!(
        elements(&xml, "member_of_group"),
        ["rosidl_interface_packages"]
    );
    assert_eq!(elements(&xml, "build_type"), ["ament_cmake"]);
    // The ROS package and the Rust crate are one thing and carry one version.
    assert_eq!(elements(&xml, "version"), [env!("CARGO_PKG_VERSION")]);
}

/// The whitespace-separated words of the first `command( … )` call, quotes removed.
fn cmake_call(text: &str, command: &str) -> Vec<String> {
    let start = text
        .find(&format!("{command}("))
        .unwrap_or_else(|| panic!("CMakeLists.txt has no {command}(…)"));
    let args = &text[start + command.len() + 1..];
    let end = args
        .find(')')
        .unwrap_or_else(|| panic!("{command}( is not closed"));
    args[..end]
        .lines()
        .map(|l| l.split('#').next().unwrap_or_default())
        .flat_map(str::split_whitespace)
        .map(|w| w.trim_matches('"').to_string())
        .collect()
}

#[test]
fn cmakelists_generates_every_msg_with_the_package_dependencies() {
    let cmake = read("CMakeLists.txt");
    let xml = read("package.xml");
    assert_eq!(cmake_call(&cmake, "project"), ["genmapping_msgs"]);

    let args = cmake_call(&cmake, "rosidl_generate_interfaces");
    assert_eq!(args.first().map(String::as_str), Some("${PROJECT_NAME}"));
    let keyword = args
        .iter()
        .position(|a| a == "DEPENDENCIES")
        .expect("no DEPENDENCIES");
    let listed: BTreeSet<String> = args[1..keyword].iter().cloned().collect();
    let on_disk: BTreeSet<String> = fs::read_dir(package_dir().join("msg"))
        .unwrap()
        .map(|f| f.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".msg"))
        .map(|n| format!("msg/{n}"))
        .collect();
    assert_eq!(listed, on_disk, "rosidl_generate_interfaces vs msg/*.msg");

    let deps: BTreeSet<String> = args[keyword + 1..].iter().cloned().collect();
    let mut declared: BTreeSet<String> = elements(&xml, "depend").into_iter().collect();
    declared.extend(elements(&xml, "build_depend"));
    assert_eq!(deps, declared, "DEPENDENCIES vs package.xml <depend>");

    for package in deps
        .iter()
        .map(String::as_str)
        .chain(["ament_cmake", "rosidl_default_generators"])
    {
        assert!(
            cmake.contains(&format!("find_package({package} REQUIRED)")),
            "CMakeLists.txt does not find_package({package})"
        );
    }
    assert!(cmake.contains("ament_package()"));
}

#[test]
fn msg_files_use_only_declared_packages() {
    // A type from a package missing in package.xml would break the colcon build.
    let xml = read("package.xml");
    let declared: BTreeSet<String> = elements(&xml, "depend").into_iter().collect();
    for item in fs::read_dir(package_dir().join("msg")).unwrap() {
        let path = item.unwrap().path();
        let def = tests::msgdef::parse(&fs::read_to_string(&path).unwrap()).unwrap();
        for field in def.fields {
            if let Some((package, _)) = field.ty.split_once('/') {
                assert!(
                    declared.contains(package),
                    "{}: {} uses undeclared package {package}",
                    path.display(),
                    field.name
                );
            }
        }
    }
}
