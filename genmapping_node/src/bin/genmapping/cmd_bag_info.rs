//! `genmapping bag-info`: what a rosbag2 bag holds, laid out like `ros2 bag info`.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use genmapping::bag::Bag;

/// Arguments of `genmapping bag-info`.
#[derive(Debug, Args)]
pub struct BagInfoArgs {
    /// Bag directory (metadata.yaml + storage files) or a bare .mcap / .db3 file.
    #[arg(value_name = "BAG")]
    bag: PathBuf,
    /// Also read every message, to check the files end to end (reports the first fault).
    #[arg(long)]
    check: bool,
}

/// Runs `genmapping bag-info`.
pub fn run(args: BagInfoArgs) -> Result<()> {
    // The library error already names the file.
    let bag = Bag::open(&args.bag).context("opening the bag")?;
    print!("{}", render(&bag));
    if args.check {
        let mut read = 0u64;
        for item in bag.messages() {
            item.with_context(|| format!("after {read} good messages"))?;
            read += 1;
        }
        println!("Check:             all {read} messages read");
    }
    Ok(())
}

/// Seconds with nanoseconds, as `ros2 bag info` prints durations and stamps.
fn seconds(ns: u64) -> String {
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

/// A byte count in the largest binary unit that keeps it ≥ 1.
fn size(bytes: u64) -> String {
    let units = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut value = bytes as f64;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < units.len() {
        value /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{bytes} B")
    } else {
        format!("{value:.1} {}", units[unit])
    }
}

/// The report: files, size, storage, duration, start/end, counts, one line per topic.
fn render(bag: &Bag) -> String {
    let mut out = String::new();
    let names: Vec<String> = bag
        .files()
        .iter()
        .map(|f| {
            f.file_name().map_or_else(
                || f.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            )
        })
        .collect();
    let bytes: u64 = bag
        .files()
        .iter()
        .filter_map(|f| std::fs::metadata(f).ok())
        .fold(0u64, |n, m| n.saturating_add(m.len()));
    let pad = "                   ";
    // Writing into a String cannot fail.
    let _ = writeln!(
        out,
        "Files:             {}",
        names.join(&format!("\n{pad}"))
    );
    let _ = writeln!(out, "Bag size:          {}", size(bytes));
    let _ = writeln!(out, "Storage id:        {}", bag.storage().identifier());
    if let Some(distro) = bag
        .metadata()
        .map(|m| m.ros_distro.as_str())
        .filter(|d| !d.is_empty())
    {
        let _ = writeln!(out, "ROS Distro:        {distro}");
    }
    let _ = writeln!(out, "Duration:          {}s", seconds(bag.duration_ns()));
    if let (Some(start), Some(end)) = (bag.start_time_ns(), bag.end_time_ns()) {
        let _ = writeln!(out, "Start:             {}", seconds(start));
        let _ = writeln!(out, "End:               {}", seconds(end));
    }
    let _ = writeln!(out, "Messages:          {}", bag.message_count());
    let name_width = bag.topics().iter().map(|t| t.name.len()).max().unwrap_or(0);
    let type_width = bag
        .topics()
        .iter()
        .map(|t| t.type_name.len())
        .max()
        .unwrap_or(0);
    for (i, t) in bag.topics().iter().enumerate() {
        let label = if i == 0 { "Topic information: " } else { pad };
        let _ = writeln!(
            out,
            "{label}Topic: {:name_width$} | Type: {:type_width$} | Count: {} | Serialization Format: {}",
            t.name, t.type_name, t.message_count, t.serialization_format
        );
    }
    if bag.topics().is_empty() {
        let _ = writeln!(out, "Topic information:");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use genmapping::bag::{BagWriter, Qos};
    use genmapping_msgs::std_msgs::Header;
    use genmapping_msgs::tf2_msgs::TFMessage;

    #[test]
    fn report_lists_topics_counts_and_duration() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("info_bag");
        let mut w = BagWriter::create(&dir).unwrap();
        let h = w
            .add_topic::<Header>("/header", Qos::RELIABLE_VOLATILE)
            .unwrap();
        let tf = w
            .add_topic::<TFMessage>("/tf_static", Qos::LATCHED)
            .unwrap();
        for i in 0..3u64 {
            w.write(&h, 1_500_000_000 + i * 250_000_000, &Header::default())
                .unwrap();
        }
        w.write(&tf, 1_600_000_000, &TFMessage::default()).unwrap();
        w.finish().unwrap();
        let text = render(&Bag::open(&dir).unwrap());
        assert!(
            text.contains("Files:             info_bag_0.mcap\n"),
            "{text}"
        );
        assert!(text.contains("Storage id:        mcap\n"));
        assert!(text.contains("ROS Distro:        jazzy\n"));
        assert!(text.contains("Duration:          0.500000000s\n"), "{text}");
        assert!(text.contains("Start:             1.500000000\n"));
        assert!(text.contains("End:               2.000000000\n"));
        assert!(text.contains("Messages:          4\n"));
        assert!(text.contains(
            "Topic information: Topic: /header    | Type: std_msgs/msg/Header    | Count: 3 | Serialization Format: cdr\n"
        ), "{text}");
        assert!(text.contains("Topic: /tf_static | Type: tf2_msgs/msg/TFMessage | Count: 1 |"));
        assert_eq!(size(512), "512 B");
        assert_eq!(size(3 * 1024 * 1024 / 2), "1.5 MiB");
    }
}
