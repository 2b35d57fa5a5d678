//! Tests across the params modules: the shipped file, validation of every key, the command line.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::*;

fn shipped() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../params/genmapping.yaml")
}

fn map(pairs: &[(&str, ParamValue)]) -> BTreeMap<String, ParamValue> {
    pairs
        .iter()
        .map(|(k, v)| (k.to_string(), v.clone()))
        .collect()
}

fn s(v: &str) -> ParamValue {
    ParamValue::String(v.into())
}

fn strs(v: &[&str]) -> ParamValue {
    ParamValue::StringArray(v.iter().map(|s| s.to_string()).collect())
}

fn root() -> NodeIdentity {
    NodeIdentity::new(NODE_NAME, "/").unwrap()
}

#[test]
fn shipped_file_is_the_defaults_and_has_every_parameter() {
    let file = ParamsFile::load(shipped()).unwrap();
    assert_eq!(file.sections.len(), 1);
    assert_eq!(file.sections[0].node, "/genmapping_node");
    let values = file.values_for("/genmapping_node");
    let params = NodeParams::from_values(&values).unwrap();
    assert_eq!(params, NodeParams::default());
    // Same keys and same values as the typed defaults, so the file and the table cannot drift.
    assert_eq!(values, NodeParams::default().to_values());
    for d in NodeParams::descriptors() {
        assert_eq!(values.get(d.name), Some(&d.default), "{}", d.name);
    }
    assert_eq!(values.len(), NodeParams::descriptors().len());
}

#[test]
fn the_online_params_file_turns_on_overpass_and_the_cache_only() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../params");
    let base = ParamsFile::load(dir.join("genmapping.yaml")).unwrap();
    let online = ParamsFile::load(dir.join("genmapping_online.yaml")).unwrap();
    let mut values = base.values_for("/genmapping_node");
    values.extend(online.values_for("/genmapping_node"));
    let p = NodeParams::from_values(&values).unwrap();
    let url = p.osm.overpass_url.clone().unwrap();
    assert!(url.starts_with("https://"), "{url}");
    assert!(p.osm.uses_tiles());
    let mut want = NodeParams::default();
    want.osm.overpass_url = Some(url);
    assert_eq!(p, want, "only the online source differs from the defaults");
}

#[test]
fn osm_source_parameters_are_checked() {
    let bad = [
        (
            "osm.overpass_url",
            s("ftp://example.org/api"),
            "neither https nor http",
        ),
        (
            "osm.overpass_url",
            s("http://overpass.example.org/api"),
            "plain http",
        ),
        ("osm.overpass_url", s("not a url"), "not an http(s) URL"),
        ("osm.zoom", ParamValue::Integer(11), "12 to 17"),
        ("osm.zoom", ParamValue::Integer(18), "12 to 17"),
        ("osm.timeout", ParamValue::Double(0.0), "> 0"),
        ("osm.timeout", ParamValue::Double(1e9), "at most 600"),
        ("osm.prefetch_ahead", ParamValue::Double(-1.0), ">= 0"),
        ("osm.prefetch_ahead", ParamValue::Double(f64::NAN), "finite"),
    ];
    for (key, value, reason) in bad {
        let e = NodeParams::from_values(&map(&[(key, value.clone())])).unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains(key) && text.contains(reason),
            "{key} {value}: {text}"
        );
    }
    // Loopback http is a test server; any host with allow_http is a depot server.
    let p = NodeParams::from_values(&map(&[(
        "osm.overpass_url",
        s("http://127.0.0.1:8080/api/interpreter"),
    )]))
    .unwrap();
    assert!(p.osm.uses_tiles() && p.osm.has_source());
    let p = NodeParams::from_values(&map(&[
        ("osm.overpass_url", s("http://depot.lan/api/interpreter")),
        ("osm.allow_http", ParamValue::Bool(true)),
    ]))
    .unwrap();
    assert_eq!(
        p.osm.overpass_url.as_deref(),
        Some("http://depot.lan/api/interpreter")
    );
    // "" is off for the folder and the server, the default folder for the cache.
    let p = NodeParams::from_values(&map(&[
        ("osm.tiles_dir", s("")),
        ("osm.overpass_url", s("")),
        ("osm.cache_dir", s("")),
    ]))
    .unwrap();
    assert!(!p.osm.has_source());
}

#[test]
fn defaults_are_the_documented_values() {
    let p = NodeParams::default();
    assert_eq!(
        p.cameras,
        [
            "cam_front_left",
            "cam_front",
            "cam_front_right",
            "cam_back_left",
            "cam_back",
            "cam_back_right"
        ]
    );
    assert_eq!(p.image_topic("cam_front"), "/cam_front/image_raw");
    assert_eq!(p.camera_info_topic("cam_back"), "/cam_back/camera_info");
    assert_eq!(p.topics.gps, "/gps/fix");
    assert_eq!(p.frames.heading, "map");
    let grid = p.grid.bev_grid().unwrap();
    assert_eq!((grid.cols, grid.rows), (400, 200));
    assert_eq!(p.osm.highways.len(), 15);
    assert_eq!(p.osm.thickness_cells, 5);
    assert_eq!(
        p.sync.slop_duration(),
        std::time::Duration::from_millis(100)
    );
    let odd = SyncParams {
        slop: -1.0,
        camera_timeout: 1e300,
    };
    assert_eq!(odd.slop_duration(), std::time::Duration::ZERO);
    assert_eq!(odd.camera_timeout_duration(), std::time::Duration::MAX);
    assert_eq!(p.model.config, ModelConfig::Lite);
    assert!(p.publish.debug_ipm && !p.use_sim_time && p.dds.interfaces.is_empty());
    assert!(p.validate().is_ok());

    let compressed = p.with_value("image_transport", s("compressed")).unwrap();
    assert_eq!(
        compressed.image_topic("cam_front"),
        "/cam_front/image_raw/compressed"
    );
}

#[test]
fn descriptors_cover_every_value_once() {
    let d = NodeParams::descriptors();
    let names: Vec<&str> = d.iter().map(|d| d.name).collect();
    let keys: Vec<String> = NodeParams::default().to_values().into_keys().collect();
    let mut sorted = names.clone();
    sorted.sort_unstable();
    assert_eq!(sorted, keys);
    for d in &d {
        assert_eq!(d.default.param_type(), d.ty, "{}", d.name);
        assert!(!d.description.is_empty());
    }
    assert_eq!(names[0], "cameras");
    assert_eq!(*names.last().unwrap(), "use_sim_time");
}

#[test]
fn round_trip_through_flat_values() {
    let mut p = NodeParams {
        cameras: vec!["front".into(), "rear".into()],
        image_transport: ImageTransport::Compressed,
        ..NodeParams::default()
    };
    p.topics.image = "cams/{camera}/image".into();
    p.rig_file = Some("params/rigs/nuscenes.yaml".into());
    p.grid.range_x = [-40.0, 40.0];
    p.grid.resolution = 0.2;
    p.ipm.plane_height = -0.1;
    p.osm.map_file = Some("params/osm/helsinki.osm.pbf".into());
    p.osm.highways = vec!["primary".into()];
    p.osm.thickness_cells = 7;
    p.sync.slop = 0.05;
    p.model.config = ModelConfig::Paper;
    p.model.weights = Some("w.bpk".into());
    p.publish.debug_ipm = false;
    p.dds.interfaces = vec!["lo".into()];
    p.use_sim_time = true;
    let values = p.to_values();
    assert_eq!(values["rig_file"], s("params/rigs/nuscenes.yaml"));
    assert_eq!(values["osm.thickness_cells"], ParamValue::Integer(7));
    assert_eq!(NodeParams::from_values(&values).unwrap(), p);
    let d = NodeParams::default();
    assert_eq!(NodeParams::from_values(&d.to_values()).unwrap(), d);
    assert_eq!(NodeParams::from_values(&BTreeMap::new()).unwrap(), d);
}

#[test]
fn integers_are_accepted_for_doubles_but_not_the_reverse() {
    let p = NodeParams::from_values(&map(&[
        ("ipm.plane_height", ParamValue::Integer(0)),
        ("sync.camera_timeout", ParamValue::Integer(5)),
        ("grid.range_y", ParamValue::IntegerArray(vec![-20, 20])),
    ]))
    .unwrap();
    assert_eq!(p.ipm.plane_height, 0.0);
    assert_eq!(p.sync.camera_timeout, 5.0);
    assert_eq!(p.grid.range_y, [-20.0, 20.0]);

    let e = NodeParams::from_values(&map(&[("osm.thickness_cells", ParamValue::Double(5.0))]))
        .unwrap_err();
    assert_eq!(
        e.errors,
        [ParamError::TypeMismatch {
            key: "osm.thickness_cells".into(),
            expected: ParamType::Integer,
            found: ParamType::Double,
            value: "5.0".into(),
        }]
    );
}

/// A key, a bad value for it, and what the error must say.
type BadValue = (&'static str, ParamValue, &'static str);

/// Bad values of the camera list, transport, topics, frames and rig file.
fn bad_names_and_topics() -> Vec<BadValue> {
    use ParamValue as V;
    vec![
        ("cameras", s("cam_front"), "expected string[]"),
        ("cameras", strs(&[]), "empty"),
        (
            "cameras",
            strs(&["a", "b", "a"]),
            "\"a\" appears more than once",
        ),
        ("cameras", strs(&["cam front"]), "whitespace"),
        ("cameras", strs(&["/cam_front"]), "relative"),
        ("cameras", strs(&["9cam"]), "starts with a digit"),
        ("cameras", strs(&["cam-front"]), "not allowed"),
        ("image_transport", s("theora"), "unknown transport"),
        ("image_transport", V::Integer(1), "expected string"),
        (
            "topics.image",
            s("/camera/image_raw"),
            "must contain {camera}",
        ),
        ("topics.image", s("/{camera}//image"), "'//'"),
        ("topics.image", s("/{camera}/image/"), "ends with '/'"),
        ("topics.image", s("/{camera}/{cam}/image"), "only {camera}"),
        ("topics.image", V::Bool(true), "expected string"),
        (
            "topics.camera_info",
            s("/camera_info"),
            "must contain {camera}",
        ),
        ("topics.camera_info", s("/{camera}/info?"), "not allowed"),
        ("topics.gps", s("/gps//fix"), "'//'"),
        ("topics.gps", s("/{camera}/fix"), "not substituted"),
        ("topics.gps", s(""), "empty"),
        ("frames.base_link", s(""), "empty"),
        ("frames.base_link", s("/base_link"), "leading '/'"),
        ("frames.heading", s("my map"), "whitespace"),
        ("frames.heading", s("base_link"), "must differ"),
        ("rig_file", V::Integer(0), "expected string"),
    ]
}

/// Bad values of the grid and the IPM plane.
fn bad_grid_and_ipm() -> Vec<BadValue> {
    use ParamValue as V;
    vec![
        (
            "grid.range_x",
            V::DoubleArray(vec![30.0, -30.0]),
            "increasing",
        ),
        ("grid.range_x", V::DoubleArray(vec![1.0, 1.0]), "increasing"),
        (
            "grid.range_x",
            V::DoubleArray(vec![f64::NAN, 30.0]),
            "finite",
        ),
        (
            "grid.range_x",
            V::DoubleArray(vec![-30.0, f64::INFINITY]),
            "finite",
        ),
        (
            "grid.range_x",
            V::DoubleArray(vec![-30.0]),
            "expected [min, max]",
        ),
        (
            "grid.range_x",
            V::DoubleArray(vec![-1000.0, 1000.0]),
            "at most 4096",
        ),
        ("grid.range_x", s("[-30, 30]"), "expected double[]"),
        (
            "grid.range_y",
            V::DoubleArray(vec![0.0, -15.0]),
            "increasing",
        ),
        (
            "grid.range_y",
            V::DoubleArray(vec![-1000.0, 1000.0]),
            "at most 4096",
        ),
        ("grid.range_y", strs(&["a", "b"]), "expected double[]"),
        ("grid.resolution", V::Double(0.0), "> 0"),
        ("grid.resolution", V::Double(-0.15), "> 0"),
        ("grid.resolution", V::Double(f64::NAN), "finite"),
        ("grid.resolution", s("0.15"), "expected double"),
        ("ipm.plane_height", V::Double(f64::INFINITY), "finite"),
        ("ipm.plane_height", V::Bool(false), "expected double"),
        ("ipm.decode_pixels_per_cell", V::Double(0.0), "0.125 to 64"),
        ("ipm.decode_pixels_per_cell", V::Double(65.0), "0.125 to 64"),
        (
            "ipm.decode_pixels_per_cell",
            V::Double(f64::INFINITY),
            "0.125 to 64",
        ),
        ("ipm.decode_pixels_per_cell", s("2 px"), "expected double"),
    ]
}

/// Bad values of the OSM prior's keys.
fn bad_osm() -> Vec<BadValue> {
    use ParamValue as V;
    vec![
        ("osm.map_file", V::StringArray(vec![]), "expected string"),
        ("osm.tiles_dir", V::Integer(1), "expected string"),
        (
            "osm.overpass_url",
            s("ftp://example.org/api"),
            "neither https nor http",
        ),
        (
            "osm.overpass_url",
            s("http://overpass.example.org/api/interpreter"),
            "plain http to a remote host",
        ),
        ("osm.overpass_url", V::Bool(true), "expected string"),
        ("osm.allow_http", s("yes"), "expected bool"),
        ("osm.cache_dir", V::Double(1.0), "expected string"),
        ("osm.zoom", V::Integer(11), "12 to 17"),
        ("osm.zoom", V::Double(15.0), "expected integer"),
        ("osm.timeout", V::Double(0.0), "> 0"),
        ("osm.timeout", V::Double(601.0), "at most 600"),
        ("osm.prefetch_ahead", V::Double(-1.0), ">= 0"),
        ("osm.prefetch_ahead", V::Double(1e6), "at most 5000"),
        ("osm.highways", strs(&[]), "empty"),
        (
            "osm.highways",
            strs(&["primary", "primary"]),
            "more than once",
        ),
        ("osm.highways", strs(&[""]), "empty"),
        ("osm.thickness_cells", V::Integer(0), "1 to 50"),
        ("osm.thickness_cells", V::Integer(51), "1 to 50"),
        ("osm.thickness_cells", V::Integer(-5), "1 to 50"),
    ]
}

/// Bad values of heading, sync, model, publish, limits, DDS and sim time.
fn bad_heading_sync_and_the_rest() -> Vec<BadValue> {
    use ParamValue as V;
    vec![
        ("heading.min_course_distance", V::Double(0.0), "> 0"),
        ("heading.min_course_distance", V::Double(-2.0), "> 0"),
        ("heading.min_course_distance", s("2 m"), "expected double"),
        ("sync.slop", V::Double(-0.1), ">= 0"),
        ("sync.slop", V::Double(f64::NAN), "finite"),
        ("sync.camera_timeout", V::Double(0.0), "> 0"),
        ("sync.camera_timeout", V::Integer(-1), "> 0"),
        ("model.config", s("huge"), "expected lite or paper"),
        ("model.weights", V::Bool(true), "expected string"),
        ("publish.debug_ipm", s("true"), "expected bool"),
        ("publish.debug_ipm", V::Integer(1), "expected bool"),
        ("publish.debug_osm_prior", s("false"), "expected bool"),
        ("limits.max_image_pixels", V::Integer(0), "1 to 268435456"),
        (
            "limits.max_image_pixels",
            V::Integer(1 << 40),
            "1 to 268435456",
        ),
        (
            "limits.max_image_pixels",
            V::Double(1e6),
            "expected integer",
        ),
        ("dds.interfaces", strs(&["lo", "lo"]), "more than once"),
        ("dds.interfaces", s("lo"), "expected string[]"),
        ("use_sim_time", V::Integer(0), "expected bool"),
    ]
}

/// Every key, one bad value each (type and value problems): the error names exactly that key.
#[test]
fn every_bad_value_names_its_key() {
    let mut cases = bad_names_and_topics();
    cases.extend(bad_grid_and_ipm());
    cases.extend(bad_osm());
    cases.extend(bad_heading_sync_and_the_rest());
    let mut covered = std::collections::BTreeSet::new();
    for (key, value, reason) in cases {
        let e = NodeParams::from_values(&map(&[(key, value.clone())])).unwrap_err();
        assert_eq!(e.errors.len(), 1, "{key} = {value}: {e}");
        assert_eq!(e.errors[0].key(), key, "{key} = {value}: {e}");
        let msg = e.to_string();
        assert!(msg.contains(&format!("`{key}`")), "{msg}");
        assert!(
            msg.contains(reason),
            "{key} = {value}: {msg:?} lacks {reason:?}"
        );
        covered.insert(key);
    }
    for d in NodeParams::descriptors() {
        assert!(covered.contains(d.name), "no bad-value case for {}", d.name);
    }
}

#[test]
fn several_problems_are_all_reported_in_table_order() {
    let e = NodeParams::from_values(&map(&[
        ("sync.slop", ParamValue::Double(-1.0)),
        ("cameras", strs(&["a", "a"])),
        ("grid.resolution", ParamValue::Double(0.0)),
    ]))
    .unwrap_err();
    let keys: Vec<&str> = e.errors.iter().map(ParamError::key).collect();
    assert_eq!(keys, ["cameras", "grid.resolution", "sync.slop"]);
    assert!(e.to_string().starts_with("3 invalid parameters:"));
    assert!(e.for_key("sync.slop").is_some());
}

#[test]
fn unknown_keys_are_named_and_ros_keys_ignored() {
    let e = NodeParams::from_values(&map(&[("sync.slope", ParamValue::Double(0.1))])).unwrap_err();
    assert_eq!(
        e.errors,
        [ParamError::Unknown {
            key: "sync.slope".into(),
            suggestion: Some("sync.slop".into()),
        }]
    );
    assert!(e.to_string().contains("did you mean `sync.slop`"));
    let e = NodeParams::from_values(&map(&[("zzz", ParamValue::Bool(true))])).unwrap_err();
    assert_eq!(
        e.errors,
        [ParamError::Unknown {
            key: "zzz".into(),
            suggestion: None
        }]
    );

    let p = NodeParams::from_values(&map(&[
        ("use_sim_time", ParamValue::Bool(true)),
        (
            "qos_overrides./tf.subscription.depth",
            ParamValue::Integer(100),
        ),
        ("start_type_description_service", ParamValue::Bool(false)),
    ]))
    .unwrap();
    assert!(p.use_sim_time);
}

#[test]
fn single_camera_patterns_need_no_placeholder() {
    let p = NodeParams::from_values(&map(&[
        ("cameras", strs(&["front"])),
        ("topics.image", s("/image")),
        ("topics.camera_info", s("/camera_info")),
    ]))
    .unwrap();
    assert_eq!(p.image_topic("front"), "/image");
    // Relative and private patterns are valid ROS names too; they resolve against the node.
    let p = NodeParams::from_values(&map(&[("topics.image", s("~/{camera}/image"))])).unwrap();
    assert_eq!(p.image_topic("cam_front"), "~/cam_front/image");
}

#[test]
fn ros_args_are_parsed_exactly() {
    let argv = [
        "genmapping_node",
        "--verbose",
        "--ros-args",
        "--params-file",
        "F",
        "-p",
        "sync.slop:=0.2",
        "-r",
        "__node:=mapper",
        "-r",
        "__ns:=/car1",
        "-r",
        "/gps/fix:=/ublox/fix",
        "--",
        "extra",
    ];
    let parsed = parse_args(argv).unwrap();
    assert_eq!(parsed.user_args, ["genmapping_node", "--verbose", "extra"]);
    assert_eq!(
        parsed.ros,
        RosArgs {
            params_files: vec![PathBuf::from("F")],
            params: vec![ParamOverride {
                node: None,
                name: "sync.slop".into(),
                value: ParamValue::Double(0.2),
            }],
            remaps: vec![
                RemapRule {
                    node: None,
                    remap: Remap::NodeName("mapper".into()),
                },
                RemapRule {
                    node: None,
                    remap: Remap::Namespace("/car1".into()),
                },
                RemapRule {
                    node: None,
                    remap: Remap::Name {
                        from: "/gps/fix".into(),
                        to: "/ublox/fix".into(),
                    },
                },
            ],
            log_levels: vec![],
            enclave: None,
            ignored: vec![],
        }
    );

    let id = parsed.ros.identity(NODE_NAME, "/").unwrap();
    assert_eq!(id, NodeIdentity::new("mapper", "/car1").unwrap());
    assert_eq!(id.fqn(), "/car1/mapper");
    let names = parsed.ros.resolver(&id).unwrap();
    assert_eq!(names.resolve("/gps/fix").unwrap(), "/ublox/fix");
    assert_eq!(
        names.resolve("~/map/divider").unwrap(),
        "/car1/mapper/map/divider"
    );
    assert_eq!(names.resolve("/tf").unwrap(), "/tf");
}

#[test]
fn design_examples_resolve() {
    let parsed = parse_args(["n", "--ros-args", "-r", "__ns:=/car1"]).unwrap();
    let id = parsed.ros.identity(NODE_NAME, "/").unwrap();
    let names = parsed.ros.resolver(&id).unwrap();
    assert_eq!(
        names.resolve("~/map/divider").unwrap(),
        "/car1/genmapping_node/map/divider"
    );
    assert_eq!(names.resolve("gps/fix").unwrap(), "/car1/gps/fix");
    assert_eq!(names.resolve("/tf").unwrap(), "/tf");
    let p = NodeParams::default();
    assert_eq!(
        names.resolve(&p.image_topic("cam_front")).unwrap(),
        "/cam_front/image_raw"
    );
}

#[test]
fn several_sections_every_flag_and_targeted_rules() {
    let argv = [
        "prog",
        "--ros-args",
        "--param",
        "genmapping_node:publish.debug_ipm:=false",
        "--remap",
        "other:__node:=nope",
        "-r",
        "genmapping_node:gps/fix:=fix",
        "--log-level",
        "debug",
        "--",
        "user1",
        "--ros-args",
        "--log-level",
        "genmapping_node:=WARN",
        "-e",
        "/enclave",
        "--enclave",
        "/e2",
        "--disable-rosout-logs",
        "--log-config-file",
        "log.conf",
        "-r",
        "genmapping_node:__ns:=/car2",
    ];
    let parsed = parse_args(argv).unwrap();
    assert_eq!(parsed.user_args, ["prog", "user1"]);
    let ros = &parsed.ros;
    assert_eq!(
        ros.params,
        [ParamOverride {
            node: Some("genmapping_node".into()),
            name: "publish.debug_ipm".into(),
            value: ParamValue::Bool(false),
        }]
    );
    assert_eq!(
        ros.log_levels,
        [
            LogLevelRule {
                logger: None,
                level: LogLevel::Debug
            },
            LogLevelRule {
                logger: Some("genmapping_node".into()),
                level: LogLevel::Warn
            },
        ]
    );
    assert_eq!(ros.enclave.as_deref(), Some("/e2"));
    assert_eq!(
        ros.ignored,
        ["--disable-rosout-logs", "--log-config-file log.conf"]
    );
    // `other:__node` targets another node; ours keeps its name and takes the targeted namespace.
    let id = ros.identity(NODE_NAME, "/").unwrap();
    assert_eq!(id.fqn(), "/car2/genmapping_node");
    assert_eq!(
        ros.resolver(&id).unwrap().resolve("gps/fix").unwrap(),
        "/car2/fix"
    );
    // The targeted `-p` names `/genmapping_node` (rcl adds the slash), so in /car2 it does not
    // apply; in the root namespace it does.
    assert!(ros.param_overrides(&id).unwrap().values.is_empty());
    let root_values = ros.param_overrides(&root()).unwrap().values;
    assert_eq!(root_values["publish.debug_ipm"], ParamValue::Bool(false));
    // Without `--ros-args` nothing is taken.
    let plain = parse_args(["prog", "-p", "x:=1", "--"]).unwrap();
    assert_eq!(plain.user_args, ["prog", "-p", "x:=1", "--"]);
    assert_eq!(plain.ros, RosArgs::default());
}

#[test]
fn bad_ros_args_are_rejected_clearly() {
    let err = |args: &[&str]| {
        let mut argv = vec!["prog", "--ros-args"];
        argv.extend_from_slice(args);
        parse_args(argv).unwrap_err()
    };
    assert_eq!(
        err(&["--bogus"]),
        RosArgsError::UnknownFlag("--bogus".into())
    );
    assert!(
        err(&["--bogus"])
            .to_string()
            .contains("unknown ROS argument `--bogus`")
    );
    assert_eq!(err(&["stray"]), RosArgsError::UnknownFlag("stray".into()));
    assert_eq!(err(&["-p"]), RosArgsError::MissingValue("-p".into()));
    assert_eq!(
        err(&["--params-file"]),
        RosArgsError::MissingValue("--params-file".into())
    );
    assert!(matches!(
        err(&["-p", "sync.slop=0.2"]),
        RosArgsError::BadParam { .. }
    ));
    assert!(matches!(err(&["-p", ":=1"]), RosArgsError::BadParam { .. }));
    assert!(matches!(
        err(&["-p", "a..b:=1"]),
        RosArgsError::BadParam { .. }
    ));
    assert!(matches!(
        err(&["-p", "x:=[1, a]"]),
        RosArgsError::BadParam { .. }
    ));
    assert!(matches!(err(&["-r", "/a"]), RosArgsError::BadRemap { .. }));
    assert!(matches!(
        err(&["-r", "/a:=/b//c"]),
        RosArgsError::BadRemap { .. }
    ));
    assert!(matches!(
        err(&["-r", "__ns:=car1"]),
        RosArgsError::BadRemap { .. }
    ));
    assert!(matches!(
        err(&["-r", "__node:=a/b"]),
        RosArgsError::BadRemap { .. }
    ));
    assert!(matches!(
        err(&["-r", "rostopic://a:=b"]),
        RosArgsError::BadRemap { .. }
    ));
    assert!(matches!(
        err(&["--log-level", "loud"]),
        RosArgsError::BadLogLevel { .. }
    ));
}

#[test]
fn cli_arrays_and_bad_cli_values() {
    let parsed = parse_args(["p", "--ros-args", "-p", "grid.range_x:=[-40, 40]"]).unwrap();
    assert_eq!(
        parsed.ros.params[0].value,
        ParamValue::IntegerArray(vec![-40, 40])
    );
    let p = parsed.ros.node_params(&root()).unwrap();
    assert_eq!(p.grid.range_x, [-40.0, 40.0]);
    assert_eq!(p.grid.bev_grid().unwrap().cols, 533);

    let parsed = parse_args(["p", "--ros-args", "-p", "cameras:=[a,a]"]).unwrap();
    match parsed.ros.node_params(&root()) {
        Err(LoadError::Config(e)) => {
            assert_eq!(e.errors.len(), 1);
            assert_eq!(e.errors[0].key(), "cameras");
            assert!(e.to_string().contains("appears more than once"));
        }
        other => panic!("expected a config error, got {other:?}"),
    }
}

#[test]
fn files_then_cli_in_order() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.yaml");
    let b = dir.path().join("b.yaml");
    std::fs::write(
        &a,
        "/**:\n  ros__parameters:\n    sync: {slop: 0.3, camera_timeout: 4.0}\n    osm.thickness_cells: 3\n\
         genmapping_node:\n  ros__parameters:\n    sync:\n      slop: 0.25\n",
    )
    .unwrap();
    std::fs::write(
        &b,
        "/**/genmapping_node:\n  ros__parameters:\n    sync:\n      camera_timeout: 6.0\n",
    )
    .unwrap();
    let argv = [
        "p".to_string(),
        "--ros-args".into(),
        "-p".into(),
        "sync.slop:=0.2".into(),
        "--params-file".into(),
        a.display().to_string(),
        "-p".into(),
        "other_node:osm.thickness_cells:=1".into(),
        "--params-file".into(),
        b.display().to_string(),
        "-p".into(),
        "other_node:x:=1".into(),
    ];
    let ros = parse_args(argv).unwrap().ros;
    let o = ros.param_overrides(&root()).unwrap();
    // `-p` wins over every file even though it came first; b overrides a; a's specific section
    // overrides its `/**` section because it comes later in the file.
    assert_eq!(o.values["sync.slop"], ParamValue::Double(0.2));
    assert_eq!(o.sources["sync.slop"], ParamSource::CommandLine);
    assert_eq!(o.values["sync.camera_timeout"], ParamValue::Double(6.0));
    assert_eq!(
        o.sources["sync.camera_timeout"],
        ParamSource::File(b.clone())
    );
    // Targeted at another node: ignored (an unknown `x` would otherwise be an error).
    assert_eq!(o.values["osm.thickness_cells"], ParamValue::Integer(3));
    assert!(!o.values.contains_key("x"));
    let p = ros.node_params(&root()).unwrap();
    assert_eq!((p.sync.slop, p.sync.camera_timeout), (0.2, 6.0));
    assert_eq!(p.osm.thickness_cells, 3);

    // In /car1 only the wildcard sections match.
    let car1 = NodeIdentity::new(NODE_NAME, "/car1").unwrap();
    let o = ros.param_overrides(&car1).unwrap();
    assert_eq!(o.values["sync.slop"], ParamValue::Double(0.2));
    assert_eq!(o.values["osm.thickness_cells"], ParamValue::Integer(3));
    let without_cli = RosArgs {
        params: vec![],
        ..ros.clone()
    };
    assert_eq!(
        without_cli.param_overrides(&car1).unwrap().values["sync.slop"],
        ParamValue::Double(0.3)
    );

    // A missing file is an error naming it.
    let missing = parse_args(["p", "--ros-args", "--params-file", "/nonexistent.yaml"]).unwrap();
    let e = missing.ros.node_params(&root()).unwrap_err();
    assert!(matches!(e, LoadError::File(ParamsFileError::Io { .. })));
    assert!(e.to_string().contains("/nonexistent.yaml"));
}

#[test]
fn shipped_file_through_the_command_line() {
    let argv = [
        "genmapping_node".to_string(),
        "--ros-args".into(),
        "--params-file".into(),
        shipped().display().to_string(),
        "-p".into(),
        "dds.interfaces:=[lo]".into(),
        "-p".into(),
        "image_transport:=compressed".into(),
    ];
    let ros = parse_args(argv).unwrap().ros;
    let p = ros.node_params(&root()).unwrap();
    assert_eq!(p.dds.interfaces, ["lo"]);
    assert_eq!(p.image_transport, ImageTransport::Compressed);
    assert_eq!(p.cameras.len(), 6);
}

#[test]
fn readme_table_lists_every_parameter_with_its_default() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../params/README.md");
    let readme = std::fs::read_to_string(path).unwrap();
    let table: String = NodeParams::descriptors()
        .iter()
        .map(|d| {
            format!(
                "| `{}` | {} | `{}` | {} | {} |\n",
                d.name, d.ty, d.default, d.description, d.constraints
            )
        })
        .collect();
    for d in NodeParams::descriptors() {
        let row = format!("| `{}` | {} | `{}` |", d.name, d.ty, d.default);
        // The whole table is printed so that a changed parameter can be pasted in.
        assert!(
            readme.contains(&row),
            "README lacks the row {row}; the table is:\n{table}"
        );
    }
    assert!(
        readme.contains("## Rig files"),
        "README lacks the rig file section"
    );
}
