//! Approximate-time synchronization of the camera set, judged between message stamps only.
//!
//! A set is one message per camera whose stamps lie within `slop` of each other. A camera
//! counts as missing only when the newest stamp heard from any camera is `camera_timeout`
//! past that camera's last message (never the wall clock, so a replayed bag at any rate
//! behaves like the live car); sets are then made from the others and say who is missing.
//! Queues are bounded: the newest complete set wins, and everything older is dropped and
//! counted.

use std::collections::VecDeque;

/// Messages kept per camera while a set is being completed.
pub const QUEUE_DEPTH: usize = 5;

/// One synchronized camera set.
#[derive(Debug, Clone, PartialEq)]
pub struct SyncedSet<T> {
    /// Stamp of the set: the newest stamp in it, nanoseconds.
    pub stamp_ns: i64,
    /// One entry per camera, in camera order; `None` for a missing camera.
    pub messages: Vec<Option<(i64, T)>>,
}

impl<T> SyncedSet<T> {
    /// Indices of the cameras left out of this set.
    pub fn missing(&self) -> Vec<usize> {
        (0..self.messages.len())
            .filter(|&i| self.messages[i].is_none())
            .collect()
    }
}

/// Groups per-camera messages into sets.
#[derive(Debug, Clone)]
pub struct Synchronizer<T> {
    queues: Vec<VecDeque<(i64, T)>>,
    last_seen: Vec<Option<i64>>,
    first_ns: Option<i64>,
    newest_ns: i64,
    last_set_ns: Option<i64>,
    slop_ns: i64,
    timeout_ns: i64,
    dropped: u64,
}

/// How far a stamp may run ahead of the stream's newest accepted one, and how far behind it a
/// stamp means the stream restarted (a bag played again, a clock reset), nanoseconds. Judged
/// against the stream, never the wall clock: a 2018 bag replayed today must still map.
pub const MAX_STAMP_JUMP_NS: i64 = 30_000_000_000;

/// Where a stamp stands against a stream (camera images, one TF edge).
#[derive(Debug, Clone, PartialEq)]
pub enum StampCheck {
    /// Take it.
    Accept,
    /// Far behind the stream's newest: the stream restarted, its history goes.
    Restart,
    /// Negative, or far ahead of the newest: stored, it would make every real message look
    /// stale until a restart. Why, for the diagnostic.
    Refuse(String),
}

/// Judges `stamp_ns` against the stream's newest accepted stamp (`None`: nothing yet), by
/// [`MAX_STAMP_JUMP_NS`].
pub fn check_stamp(stamp_ns: i64, newest_ns: Option<i64>) -> StampCheck {
    if stamp_ns < 0 {
        return StampCheck::Refuse(format!("negative stamp {stamp_ns} ns"));
    }
    let Some(newest) = newest_ns else {
        return StampCheck::Accept;
    };
    if stamp_ns > newest.saturating_add(MAX_STAMP_JUMP_NS) {
        StampCheck::Refuse(format!(
            "stamp {:.3} s is {:.1} s ahead of the stream's newest (more than {} s)",
            stamp_ns as f64 * 1e-9,
            (stamp_ns - newest) as f64 * 1e-9,
            MAX_STAMP_JUMP_NS / 1_000_000_000
        ))
    } else if stamp_ns < newest.saturating_sub(MAX_STAMP_JUMP_NS) {
        StampCheck::Restart
    } else {
        StampCheck::Accept
    }
}

impl<T> Synchronizer<T> {
    /// A synchronizer for `cameras` cameras.
    pub fn new(cameras: usize, slop_ns: i64, timeout_ns: i64) -> Self {
        Self {
            queues: (0..cameras).map(|_| VecDeque::new()).collect(),
            last_seen: vec![None; cameras],
            first_ns: None,
            newest_ns: i64::MIN,
            last_set_ns: None,
            slop_ns: slop_ns.max(0),
            timeout_ns: timeout_ns.max(1),
            dropped: 0,
        }
    }

    /// Messages dropped so far: superseded by a newer set, too old, or beyond the queue depth.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Whether camera `i` counts as missing now.
    pub fn is_missing(&self, i: usize) -> bool {
        match self.last_seen.get(i).copied().flatten() {
            Some(t) => self.newest_ns.saturating_sub(t) > self.timeout_ns,
            // A camera never heard from is waited for for one timeout after the first message.
            None => self
                .first_ns
                .is_some_and(|f| self.newest_ns.saturating_sub(f) > self.timeout_ns),
        }
    }

    /// Where a message stamped `stamp_ns` stands against the camera stream.
    pub fn check(&self, stamp_ns: i64) -> StampCheck {
        check_stamp(stamp_ns, self.first_ns.map(|_| self.newest_ns))
    }

    /// Why a message stamped `stamp_ns` must not enter, if it must not ([`StampCheck::Refuse`]).
    pub fn refuses(&self, stamp_ns: i64) -> Option<String> {
        match self.check(stamp_ns) {
            StampCheck::Refuse(why) => Some(why),
            _ => None,
        }
    }

    /// Adds a message of camera `camera`; returns a set when this completes one. A stamp far
    /// behind the stream starts it afresh (everything queued is dropped); one that
    /// [`Self::refuses`] is dropped.
    pub fn push(&mut self, camera: usize, stamp_ns: i64, msg: T) -> Option<SyncedSet<T>> {
        let check = self.check(stamp_ns);
        if camera >= self.queues.len() || matches!(check, StampCheck::Refuse(_)) {
            self.dropped += 1;
            return None;
        }
        if check == StampCheck::Restart {
            tracing::warn!(
                "camera stamps jumped back {:.1} s: starting the stream afresh",
                (self.newest_ns - stamp_ns) as f64 * 1e-9
            );
            let dropped = self.dropped + self.queues.iter().map(|q| q.len() as u64).sum::<u64>();
            *self = Self::new(self.queues.len(), self.slop_ns, self.timeout_ns);
            self.dropped = dropped;
        }
        // Older than (or as old as) a set already made: it can never be used.
        if self
            .last_set_ns
            .is_some_and(|s| stamp_ns <= s.saturating_sub(self.slop_ns))
        {
            self.dropped += 1;
            return None;
        }
        self.first_ns.get_or_insert(stamp_ns);
        self.newest_ns = self.newest_ns.max(stamp_ns);
        let seen = &mut self.last_seen[camera];
        *seen = Some(seen.map_or(stamp_ns, |s| s.max(stamp_ns)));
        let q = &mut self.queues[camera];
        let pos = q.partition_point(|(s, _)| *s <= stamp_ns);
        q.insert(pos, (stamp_ns, msg));
        if q.len() > QUEUE_DEPTH {
            q.pop_front();
            self.dropped += 1;
        }
        self.try_emit()
    }

    /// Looks for the newest complete set among the queued messages.
    fn try_emit(&mut self) -> Option<SyncedSet<T>> {
        let active: Vec<usize> = (0..self.queues.len())
            .filter(|&i| !self.is_missing(i))
            .collect();
        if active.is_empty() {
            return None;
        }
        // Candidate pivots: every queued stamp of the active cameras, newest first. A set
        // around pivot t takes, per camera, the newest message in [t − slop, t].
        let mut pivots: Vec<i64> = active
            .iter()
            .flat_map(|&i| self.queues[i].iter().map(|(s, _)| *s))
            .collect();
        pivots.sort_unstable_by(|a, b| b.cmp(a));
        pivots.dedup();
        let chosen = pivots.into_iter().find_map(|t| {
            let picks: Option<Vec<(usize, usize)>> = active
                .iter()
                .map(|&i| {
                    self.queues[i]
                        .iter()
                        .rposition(|(s, _)| *s <= t && *s >= t.saturating_sub(self.slop_ns))
                        .map(|k| (i, k))
                })
                .collect();
            picks.map(|p| (t, p))
        })?;
        let (stamp, picks) = chosen;
        let mut messages: Vec<Option<(i64, T)>> = (0..self.queues.len()).map(|_| None).collect();
        for (i, k) in picks {
            // Everything before the pick is superseded by this newer set.
            for _ in 0..k {
                self.queues[i].pop_front();
                self.dropped += 1;
            }
            messages[i] = self.queues[i].pop_front();
        }
        // Queued messages of cameras now missing, or older than the set, are stale too.
        for q in &mut self.queues {
            while q
                .front()
                .is_some_and(|(s, _)| *s <= stamp.saturating_sub(self.slop_ns))
            {
                q.pop_front();
                self.dropped += 1;
            }
        }
        self.last_set_ns = Some(stamp);
        Some(SyncedSet {
            stamp_ns: stamp,
            messages,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: i64 = 1_000_000;

    #[test]
    fn a_stamp_far_ahead_is_refused_and_a_jump_back_restarts_the_stream() {
        let s_ns = 1_000_000_000i64;
        // A 2018 stream (stamps in 2018), one camera.
        let t0 = 1_530_000_000 * s_ns;
        let mut s = Synchronizer::new(1, s_ns / 10, 3 * s_ns);
        assert!(s.push(0, t0, ()).is_some());
        // A year ahead: refused, nothing stored, the stream goes on.
        assert!(s.refuses(t0 + 365 * 86_400 * s_ns).is_some());
        assert!(s.push(0, t0 + 365 * 86_400 * s_ns, ()).is_none());
        assert_eq!(
            s.push(0, t0 + s_ns / 2, ()).map(|x| x.stamp_ns),
            Some(t0 + s_ns / 2)
        );
        assert!(s.refuses(-5).unwrap().contains("negative"));
        assert!(s.push(0, i64::MIN, ()).is_none());
        // The bag played again from its start: the stream restarts and maps.
        assert_eq!(
            s.push(0, t0, ()).map(|x| x.stamp_ns),
            None,
            "within 30 s: stale"
        );
        let mut s = Synchronizer::new(1, s_ns / 10, 3 * s_ns);
        assert!(s.push(0, t0 + 100 * s_ns, ()).is_some());
        assert_eq!(s.push(0, t0, ()).map(|x| x.stamp_ns), Some(t0));
    }

    #[test]
    fn cameras_firing_in_sequence_make_one_set_per_round() {
        // Six cameras 8 ms apart, rounds every 500 ms (nuScenes keyframes), slop 100 ms.
        let mut s = Synchronizer::new(6, 100 * MS, 3000 * MS);
        let mut sets = Vec::new();
        for round in 0..4 {
            for cam in 0..6 {
                let t = round * 500 * MS + cam as i64 * 8 * MS;
                if let Some(set) = s.push(cam, t, (round, cam)) {
                    sets.push(set);
                }
            }
        }
        assert_eq!(sets.len(), 4);
        for (round, set) in sets.iter().enumerate() {
            assert!(set.missing().is_empty());
            assert_eq!(set.stamp_ns, round as i64 * 500 * MS + 40 * MS);
            for (cam, m) in set.messages.iter().enumerate() {
                assert_eq!(m.as_ref().unwrap().1, (round as i64, cam));
            }
        }
        assert_eq!(s.dropped(), 0);
    }

    #[test]
    fn a_silent_camera_is_missing_only_after_the_timeout_in_stamps() {
        let mut s = Synchronizer::new(3, 50 * MS, 1000 * MS);
        let mut sets = Vec::new();
        for round in 0..10i64 {
            for cam in 0..3 {
                // Camera 2 stops after round 1.
                if cam == 2 && round > 1 {
                    continue;
                }
                if let Some(set) = s.push(cam, round * 200 * MS, round) {
                    sets.push(set);
                }
            }
        }
        // Rounds 0, 1 complete; rounds 2–6 wait for camera 2 (within 1 s of its last stamp
        // at 200 ms). Once a stamp past 1.2 s arrives it is missing, and the newest set the
        // others complete (round 6, at 1.2 s) comes without it.
        assert!(sets[0].missing().is_empty() && sets[1].missing().is_empty());
        let without: Vec<_> = sets.iter().filter(|s| s.missing() == [2]).collect();
        assert!(!without.is_empty());
        assert_eq!(without[0].stamp_ns, 1200 * MS);
        assert_eq!(sets.len(), 2 + 4, "sets at rounds 0, 1 and 6–9");
        assert!(s.is_missing(2) && !s.is_missing(0));
        // The newest set wins: waiting rounds were superseded and counted as dropped.
        assert!(s.dropped() > 0);
        assert_eq!(sets.last().unwrap().stamp_ns, 9 * 200 * MS);
    }

    #[test]
    fn late_messages_are_dropped_and_queues_stay_bounded() {
        let mut s = Synchronizer::new(2, 10 * MS, 3000 * MS);
        assert!(s.push(0, 100 * MS, ()).is_none());
        assert!(s.push(1, 105 * MS, ()).is_some());
        // A message from before that set can never be used.
        assert!(s.push(1, 50 * MS, ()).is_none());
        assert_eq!(s.dropped(), 1);
        // Camera 1 floods while camera 0 is silent: its queue never grows past the depth.
        for k in 0..20 {
            s.push(1, (200 + k) * MS, ());
        }
        assert!(s.queues[1].len() <= QUEUE_DEPTH);
        assert!(
            s.push(7, 0, ()).is_none(),
            "an unknown camera index is dropped"
        );
    }

    #[test]
    fn stamps_too_far_apart_make_no_set() {
        let mut s = Synchronizer::new(2, 20 * MS, 3000 * MS);
        assert!(s.push(0, 0, 'a').is_none());
        assert!(s.push(1, 50 * MS, 'b').is_none());
        // Camera 0 again, within slop of camera 1's message: set of (60 ms, 50 ms).
        let set = s.push(0, 60 * MS, 'c').unwrap();
        assert_eq!(set.messages[0], Some((60 * MS, 'c')));
        assert_eq!(set.messages[1], Some((50 * MS, 'b')));
        assert_eq!(s.dropped(), 1, "the first camera-0 message was superseded");
    }
}
