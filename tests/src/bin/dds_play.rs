//! Plays a bag's camera, calibration, GPS and TF topics onto DDS, bound to the interfaces
//! given (the tests' publisher process).
//!
//! `dds_play BAG [--rate R] [--interfaces lo,…] [--wait S] [--skip TOPIC]… [--loop S]`
//!
//! `--loop S` plays the bag again and again for S seconds, each round's stamps after the last
//! (the soak run, `tests/soak.sh`).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use genmapping::ros::dds;
use genmapping::ros::peer::{Peer, PlayOptions, play_bag};

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,rustdds=warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    let mut args = std::env::args().skip(1);
    let mut bag: Option<PathBuf> = None;
    let mut opts = PlayOptions::default();
    let mut interfaces = vec!["lo".to_string()];
    while let Some(a) = args.next() {
        let mut value = || args.next().with_context(|| format!("{a} needs a value"));
        match a.as_str() {
            "--rate" => opts.rate = value()?.parse().context("--rate")?,
            "--wait" => {
                opts.wait_for_subscribers =
                    Duration::try_from_secs_f64(value()?.parse().context("--wait")?)
                        .context("--wait: seconds ≥ 0")?
            }
            "--interfaces" => interfaces = value()?.split(',').map(str::to_string).collect(),
            "--skip" => opts.skip.push(value()?),
            "--loop" => {
                opts.loop_for = Duration::try_from_secs_f64(value()?.parse().context("--loop")?)
                    .context("--loop: seconds ≥ 0")?
            }
            s if s.starts_with('-') => bail!("unknown option {s}"),
            s => bag = Some(PathBuf::from(s)),
        }
    }
    let bag = bag.context("usage: dds_play BAG [--rate R] [--interfaces lo] [--wait S]")?;
    let domain = dds::domain_id(std::env::var("ROS_DOMAIN_ID").ok().as_deref())?;
    let mut peer = Peer::new("dds_play", domain, &interfaces)?;
    let stats = play_bag(&mut peer, &bag, &opts)?;
    println!(
        "dds_play: {} messages published in {} rounds, {} skipped",
        stats.published, stats.rounds, stats.skipped
    );
    // Reliable samples (tf_static) are re-sent until acknowledged: linger a moment.
    std::thread::sleep(Duration::from_millis(500));
    Ok(())
}
