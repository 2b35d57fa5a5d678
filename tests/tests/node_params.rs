//! `ros2 param list/get/set` against the running node, over DDS in a loopback-only namespace:
//! every parameter is declared, reads back its startup value, a valid set takes (and reads
//! back), an invalid one is refused with the reason and changes nothing, and the node says when
//! a change is in effect.

use std::path::Path;
use std::time::Duration;

use genmapping::params::{NODE_NAME, ParamValue};
use genmapping::ros::peer::Peer;
use tests::netns;
use tests::node::{ChildProcess, node_args, weights_param};

// Only a failing call waits this long.
const T: Duration = Duration::from_secs(60);

#[test]
fn parameters_list_get_and_set_over_dds() {
    if !netns::isolate(module_path!(), "parameters_list_get_and_set_over_dds") {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let weights = weights_param(tmp.path());
    let args = node_args(&["-p", &weights, "-p", "sync.slop:=0.08"]);
    let mut node = ChildProcess::start(
        "node",
        Path::new(env!("CARGO_BIN_EXE_node_under_test")),
        &args,
        tmp.path(),
    );
    let mut peer = Peer::new("param_client", 0, &["lo".to_string()]).expect("peer");
    let fqn = format!("/{NODE_NAME}");

    // The first call also waits for the node to start and its services to be discovered.
    let names = peer
        .list_parameters(&fqn, Duration::from_secs(60))
        .unwrap_or_else(|e| panic!("list_parameters: {e}\nnode:\n{}", node.log()));
    for key in [
        "cameras",
        "sync.slop",
        "sync.camera_timeout",
        "model.config",
        "dds.interfaces",
    ] {
        assert!(
            names.iter().any(|n| n == key),
            "{key} not declared: {names:?}"
        );
    }
    let failed = |what: &str, e: genmapping::ros::peer::PeerError| -> ! {
        panic!("{what}: {e}\nnode:\n{}", node.log())
    };
    let got = peer
        .get_parameters(&fqn, &["sync.slop", "model.config"], T)
        .unwrap_or_else(|e| failed("get_parameters", e));
    assert_eq!(
        got,
        vec![
            Some(ParamValue::Double(0.08)),
            Some(ParamValue::String("lite".into()))
        ]
    );

    // A live parameter: taken and read back.
    let r = peer
        .set_parameter(&fqn, "sync.slop", &ParamValue::Double(0.2), T)
        .unwrap_or_else(|e| failed("set_parameters", e));
    assert_eq!(r, Ok(()));
    let got = peer
        .get_parameters(&fqn, &["sync.slop"], T)
        .unwrap_or_else(|e| failed("get_parameters", e));
    assert_eq!(got, vec![Some(ParamValue::Double(0.2))]);

    // Refused by the same rules as the params file, naming the key; nothing changes.
    let r = peer
        .set_parameter(&fqn, "sync.slop", &ParamValue::Double(-1.0), T)
        .unwrap_or_else(|e| failed("set_parameters", e));
    let reason = r.expect_err("a negative slop is refused");
    assert!(reason.contains("sync.slop"), "{reason}");
    let r = peer
        .set_parameter(&fqn, "sync.slop", &ParamValue::String("fast".into()), T)
        .unwrap_or_else(|e| failed("set_parameters", e));
    assert!(r.is_err(), "a string for a double is refused");
    let got = peer
        .get_parameters(&fqn, &["sync.slop"], T)
        .unwrap_or_else(|e| failed("get_parameters", e));
    assert_eq!(got, vec![Some(ParamValue::Double(0.2))]);

    // The JPEG decode scale is live as well, and the node says so; out of range is refused.
    let key = "ipm.decode_pixels_per_cell";
    let r = peer
        .set_parameter(&fqn, key, &ParamValue::Double(4.0), T)
        .unwrap_or_else(|e| failed("set_parameters", e));
    assert_eq!(r, Ok(()));
    let r = peer
        .set_parameter(&fqn, key, &ParamValue::Double(0.0), T)
        .unwrap_or_else(|e| failed("set_parameters", e));
    let reason = r.expect_err("0 pixels per cell is refused");
    assert!(reason.contains(key), "{reason}");
    let got = peer
        .get_parameters(&fqn, &[key], T)
        .unwrap_or_else(|e| failed("get_parameters", e));
    assert_eq!(got, vec![Some(ParamValue::Double(4.0))]);
    let said = format!("parameter {key} changed; in effect now");
    let deadline = std::time::Instant::now() + T;
    while !node.log().contains(&said) {
        assert!(
            std::time::Instant::now() < deadline,
            "the node never said {said:?}:\n{}",
            node.log()
        );
        std::thread::sleep(Duration::from_millis(100));
    }

    node.assert_running();
    assert!(
        node.terminate(Duration::from_secs(10)),
        "clean shutdown on SIGTERM"
    );
}
