//! `docs/real_chance.py`, the real-roads chance check, reads a replay's maps as the replay
//! scored them: its IoU per class is the replay's own, and on a simulated drive it finds the
//! node far above chance and above calling every seen cell the class, closer to the true road
//! edges than random cells (also at 8-15 m from the car), the gradient detector's hits falling
//! when the truth is mirrored, and the detector and the node's boundary probability told the
//! true count beating random cells told it; the node's boundary runs along the heading as
//! much as the truth's does, and a drive this short has no frames far enough apart to compare.

use genmapping::classes::ELEMENT_CLASS_NAMES;
use genmapping::frontend::replay::{ReplayOptions, replay};
use tests::node::{node_params, pipeline, sim_bag, small_rig};
use tests::run_test_script;

/// The numbers of the script's line that starts with `label`.
fn numbers(text: &str, label: &str) -> Vec<f64> {
    let line = text
        .lines()
        .find(|l| l.starts_with(label))
        .unwrap_or_else(|| panic!("no line `{label}` in:\n{text}"));
    line.split([' ', ','])
        .filter_map(|w| w.parse().ok())
        .collect()
}

#[test]
fn the_chance_script_scores_a_replay_as_the_replay_did() {
    let dir = tempfile::tempdir().unwrap();
    let rig = small_rig(800, 450);
    let bag = sim_bag(&dir.path().join("drive"), &rig, 3, 9100);
    let params = node_params(&[]);
    let map = dir.path().join("map");
    let options = ReplayOptions {
        rate: None,
        debug_ipm: true,
    };
    let report = replay(
        &bag,
        &map,
        &params,
        pipeline(&params),
        &options,
        &mut |_| {},
        &mut |_, _| {},
    )
    .unwrap();
    let scores = report
        .scores
        .expect("a simulated drive carries ground truth");
    let text = String::from_utf8_lossy(&run_test_script("docs/real_chance.py", &[&map, &bag]))
        .into_owned();

    for (k, class) in ELEMENT_CLASS_NAMES.iter().enumerate() {
        let want = scores.iou.iou[k];
        if !want.is_finite() {
            continue;
        }
        let got = numbers(&text, &format!("{class}: "));
        let (iou, chance, every) = (got[0], got[1], got[2]);
        // The script rebuilds the class map from the published percentages, so a cell whose
        // classes tie after rounding may go the other way.
        assert!(
            (iou - want).abs() < 0.01,
            "{class}: script {iou}, replay {want}"
        );
        assert!(
            chance < iou / 3.0,
            "{class}: IoU {iou} not above chance {chance}\n{text}"
        );
        // Calling every seen cell the class scores about the truth's share of the seen cells,
        // far below a map that finds the lines.
        assert!(
            every > 0.0 && every < iou / 3.0,
            "{class}: every seen cell {every}, chance {chance}, IoU {iou}\n{text}"
        );
    }
    let p = numbers(&text, "boundary precision within 0.5 m");
    let (node, gradient, random, mirrored) = (p[1], p[2], p[3], p[4]);
    assert!(node > 0.7 && node > 2.0 * random, "{text}");
    assert!(gradient > mirrored, "{text}");
    // The ring's label holds a number of its own (0.5 m) before node, gradient and random.
    let ring = numbers(&text, "boundary precision within 0.5 m at 8-15 m");
    assert!(ring[1] > 0.7 && ring[1] > 2.0 * ring[3], "{text}");
    // Told the true count, the detector finds the renderer's crisp edges far more often than
    // random cells do ("0.5x", "1x", … are not numbers, so [1] is the 1x figure).
    let gradient = numbers(&text, "boundary IoU given the true count, gradient");
    let random = numbers(&text, "boundary IoU given the true count, random");
    assert!(gradient[1] > 2.0 * random[1], "{text}");
    // So does the node's own boundary probability, which finds the edges far better still.
    let node = numbers(&text, "boundary IoU given the true count, node");
    assert!(node[1] > 0.5 && node[1] > 2.0 * gradient[1], "{text}");
    // Line directions: three shares that add up to one, the node's boundary as much along
    // the heading as the truth's on the renderer's straight road.
    let node = numbers(
        &text,
        "boundary line directions from the heading (deg), node",
    );
    let truth = numbers(
        &text,
        "boundary line directions from the heading (deg), truth",
    );
    // The bins' labels ("<15", "15-45", ">45") are not numbers, so the shares are all there is.
    let shares = |v: &[f64]| [v[0], v[1], v[2]];
    let (node, truth) = (shares(&node), shares(&truth));
    assert!((node.iter().sum::<f64>() - 1.0).abs() < 0.02, "{text}");
    assert!(
        truth[0] > 0.5 && (node[0] - truth[0]).abs() < 0.15,
        "{text}"
    );
    assert!(
        text.contains("boundary IoU between frames 10+ apart: node n/a, truth n/a"),
        "{text}"
    );
}
