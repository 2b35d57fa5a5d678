//! Inference off the DDS threads: a one-place mailbox where the newest frame replaces an
//! unstarted older one (counted as dropped), and the worker loop that maps each frame and
//! hands the messages to a sink.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Instant;

use genmapping_msgs::genmapping::{MapElementArray, Timing};
use genmapping_msgs::nav_msgs::OccupancyGrid;
use genmapping_msgs::sensor_msgs::Image;
use genmapping_msgs::visualization_msgs::MarkerArray;

use super::convert;
use super::ingest::{Job, WorkerStatus};
use super::tracker::ElementTracker;
use crate::ipm::RgbView;
use crate::pipeline::{Frame, MapOutput, Pipeline};

/// Locks a mutex even if a thread panicked while holding it: the data here (a frame, counters)
/// stays meaningful, and the node must keep running rather than cascade the panic.
pub fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

#[derive(Debug)]
struct SlotState<T> {
    item: Option<T>,
    closed: bool,
    dropped: u64,
}

/// A mailbox of one: `put` replaces what the consumer has not taken yet.
#[derive(Debug)]
pub struct LatestSlot<T> {
    state: Mutex<SlotState<T>>,
    ready: Condvar,
}

impl<T> Default for LatestSlot<T> {
    fn default() -> Self {
        Self {
            state: Mutex::new(SlotState {
                item: None,
                closed: false,
                dropped: 0,
            }),
            ready: Condvar::new(),
        }
    }
}

impl<T> LatestSlot<T> {
    /// Puts an item; returns whether an untaken older one was dropped for it.
    pub fn put(&self, item: T) -> bool {
        let mut s = lock(&self.state);
        let replaced = s.item.replace(item).is_some();
        if replaced {
            s.dropped += 1;
        }
        drop(s);
        self.ready.notify_one();
        replaced
    }

    /// Waits for an item; `None` once the slot is closed.
    pub fn take(&self) -> Option<T> {
        let mut s = lock(&self.state);
        loop {
            if s.closed {
                return None;
            }
            if let Some(item) = s.item.take() {
                return Some(item);
            }
            s = self.ready.wait(s).unwrap_or_else(|e| e.into_inner());
        }
    }

    /// Wakes the consumer for good.
    pub fn close(&self) {
        lock(&self.state).closed = true;
        self.ready.notify_all();
    }

    /// Items dropped so far.
    pub fn dropped(&self) -> u64 {
        lock(&self.state).dropped
    }
}

/// Every message of one mapped frame.
#[derive(Debug, Clone)]
pub struct FrameMessages {
    /// `~/map/divider`, `~/map/ped_crossing`, `~/map/boundary`.
    pub grids: [OccupancyGrid; 3],
    /// `~/map/elements`.
    pub elements: MapElementArray,
    /// `~/map/markers`.
    pub markers: MarkerArray,
    /// `~/debug/ipm`, when enabled.
    pub ipm: Option<Image>,
    /// `~/debug/osm_prior`, when enabled and an OSM source is set up.
    pub osm_prior: Option<OccupancyGrid>,
}

/// Where the worker's messages go (the node's publishers; a recorder in tests).
pub trait OutputSink: Send {
    /// Publishes one frame's maps.
    fn frame(&mut self, msgs: FrameMessages);
    /// Publishes one frame's timing.
    fn timing(&mut self, t: Timing);
}

/// Output settings of the worker.
#[derive(Debug, Clone)]
pub struct OutputConfig {
    /// Frame of every output.
    pub frame_id: String,
    /// Height of the ground plane (z of the grids and points).
    pub plane_height: f64,
    /// Whether to publish `~/debug/ipm` (a live parameter).
    pub debug_ipm: Arc<AtomicBool>,
    /// Whether to publish `~/debug/osm_prior` (a live parameter; only with an OSM source).
    pub debug_osm_prior: Arc<AtomicBool>,
    /// Whether an OSM source is set up.
    pub has_osm: bool,
}

/// Turns a mapped frame into its messages, giving elements their tracked ids.
pub fn frame_messages(
    out: &MapOutput,
    tracker: &mut ElementTracker,
    cfg: &OutputConfig,
) -> FrameMessages {
    let ids = tracker.assign(&out.elements);
    let grids = [1, 2, 3].map(|c| convert::occupancy_grid(out, c, &cfg.frame_id, cfg.plane_height));
    let elements = convert::element_array(out, &ids, &cfg.frame_id, cfg.plane_height);
    let markers = convert::marker_array(&elements, &ids.vanished);
    let ipm = cfg
        .debug_ipm
        .load(Ordering::Relaxed)
        .then(|| convert::ipm_image(&out.ipm, out.stamp_ns, &cfg.frame_id));
    let osm_prior = (cfg.has_osm && cfg.debug_osm_prior.load(Ordering::Relaxed))
        .then(|| convert::prior_grid(out, &cfg.frame_id, cfg.plane_height));
    FrameMessages {
        grids,
        elements,
        markers,
        ipm,
        osm_prior,
    }
}

/// Runs one job through the pipeline.
pub fn run_job(
    pipeline: &mut Pipeline,
    job: &Job,
) -> Result<MapOutput, crate::pipeline::PipelineError> {
    let images = job
        .images
        .iter()
        .map(|i| {
            i.as_ref().map(|i| RgbView {
                width: i.width as usize,
                height: i.height as usize,
                data: &i.data,
            })
        })
        .collect();
    pipeline.run(&Frame {
        stamp_ns: job.stamp_ns,
        rig: &job.rig,
        images,
        fix: job.fix,
        yaw: job.yaw,
    })
}

/// Maps one job and hands its messages to `sink`, frame then timing: the step the node's worker
/// and `genmapping replay` share. `done_ns` gives the time the latency is measured to.
pub fn map_job(
    pipeline: &mut Pipeline,
    job: &Job,
    tracker: &mut ElementTracker,
    sink: &mut dyn OutputSink,
    cfg: &OutputConfig,
    done_ns: &dyn Fn(&MapOutput) -> i64,
) -> Result<(MapOutput, Timing), crate::pipeline::PipelineError> {
    let out = run_job(pipeline, job)?;
    let t = Instant::now();
    sink.frame(frame_messages(&out, tracker, cfg));
    let publish_ms = t.elapsed().as_secs_f64() * 1e3;
    let timing = convert::timing(
        &out,
        &cfg.frame_id,
        job.decode_ms,
        publish_ms,
        done_ns(&out),
    );
    sink.timing(timing.clone());
    Ok((out, timing))
}

/// The worker loop: until the slot closes, map each frame and publish it.
///
/// `now_ns` gives the current ROS time for the latency; `status` is shared with the
/// diagnostics.
pub fn work(
    slot: &LatestSlot<Job>,
    mut pipeline: Pipeline,
    sink: &mut dyn OutputSink,
    cfg: &OutputConfig,
    status: &Mutex<WorkerStatus>,
    now_ns: &dyn Fn() -> i64,
) {
    let mut tracker = ElementTracker::default();
    while let Some(job) = slot.take() {
        match map_job(&mut pipeline, &job, &mut tracker, sink, cfg, &|_| now_ns()) {
            Ok((out, timing)) => {
                lock(status).mapped(&out);
                tracing::debug!(
                    "mapped frame {} ns: {:.1} ms in the pipeline, {:.1} ms publishing",
                    job.stamp_ns,
                    out.times.total_ms,
                    timing.publish_ms
                );
            }
            Err(e) => {
                tracing::warn!("frame at {} ns not mapped: {e}", job.stamp_ns);
                lock(status).last_error = Some(format!("frame not mapped: {e}"));
            }
        }
        lock(status).dropped = slot.dropped();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_newest_item_wins_and_drops_are_counted() {
        let slot = LatestSlot::default();
        assert!(!slot.put(1));
        assert!(slot.put(2));
        assert!(slot.put(3));
        assert_eq!(slot.take(), Some(3));
        assert_eq!(slot.dropped(), 2);
        slot.close();
        assert_eq!(slot.take(), None);
    }

    #[test]
    fn a_waiting_consumer_wakes_for_items_and_for_close() {
        let slot = Arc::new(LatestSlot::default());
        let s = Arc::clone(&slot);
        let consumer = std::thread::spawn(move || {
            let mut got = Vec::new();
            while let Some(x) = s.take() {
                got.push(x);
            }
            got
        });
        slot.put(7);
        // Give the consumer the item before closing (closing discards what is queued).
        while lock(&slot.state).item.is_some() {
            std::thread::yield_now();
        }
        slot.close();
        assert_eq!(consumer.join().unwrap(), vec![7]);
    }
}
