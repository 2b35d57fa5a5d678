//! A writer that nobody reads holds only its history depth. RustDDS keeps up to 8192 samples a
//! reader has not acknowledged unless the topic's QoS limits them, and with no reader none is
//! ever acknowledged: the node's map layers, unsubscribed, grew it by its whole output (about
//! 0.7 MB a frame) until it held gigabytes. `dds::create_topic` sets the limits; this checks
//! the effect on the process, over loopback in its own network namespace.

use genmapping::frontend::topics::QosKind;
use genmapping::ros::peer::{Peer, Publisher};
use genmapping_msgs::nav_msgs::OccupancyGrid;
use tests::netns;

/// Resident memory of this process, KiB.
fn rss_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap()
}

#[test]
fn unread_map_and_sensor_topics_keep_only_their_depth() {
    if !netns::isolate(
        module_path!(),
        "unread_map_and_sensor_topics_keep_only_their_depth",
    ) {
        return;
    }
    let mut peer = Peer::new("memory_probe", 0, &["lo".to_string()]).unwrap();
    let grid = OccupancyGrid {
        data: vec![7; 250_000],
        ..Default::default()
    };
    // The writer cleans its history every 6 s, and freed memory stays in the allocator: so a
    // first round of samples sets the level, and a later one as large must not raise it. On a
    // loaded machine one clean-up can run late, and the round after it then grows by what it
    // had not yet freed; a writer that keeps every sample grows by as much in every round.
    // So of two later rounds, at least one must add next to nothing.
    let round = |p: &Publisher<OccupancyGrid>| {
        for _ in 0..200 {
            p.publish(grid.clone()).unwrap();
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        std::thread::sleep(std::time::Duration::from_secs(7));
        rss_kib()
    };
    for (topic, kind) in [
        ("/probe/map", QosKind::Map),
        ("/probe/tf_like", QosKind::Tf),
    ] {
        let p = peer.publisher::<OccupancyGrid>(topic, kind).unwrap();
        let first = round(&p);
        let second = round(&p);
        let third = round(&p);
        // 50 MB more a round if the writer kept every sample.
        let grown = [second.saturating_sub(first), third.saturating_sub(second)];
        assert!(
            grown.iter().any(|&g| g < 15_000),
            "{topic}: the process grew by {grown:?} KiB over two more rounds of 200 samples of 250 KB"
        );
    }
}
