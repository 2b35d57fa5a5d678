//! A TF buffer of the node's own: static and dynamic transforms from `/tf_static` and `/tf`,
//! looked up between any two connected frames at a stamp, interpolated between samples.
//!
//! ros2-client has no TF; this follows tf2's semantics: a `TransformStamped` with
//! `header.frame_id = P`, `child_frame_id = C` is the pose of C in P (it maps points in C to P);
//! `lookup(target, source, t)` gives `target_from_source` at time t; stamp 0 means the latest
//! common time; asking outside the buffered time range of a dynamic transform is an error, not
//! an extrapolation.

use std::collections::{HashMap, VecDeque};

use genmapping_msgs::geometry_msgs::TransformStamped;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use thiserror::Error;

use super::sync::{StampCheck, check_stamp};
use crate::geometry::isometry_from_transform;

/// Why a transform could not be stored or looked up.
#[derive(Debug, Error, PartialEq)]
pub enum TfError {
    /// The message is unusable (empty or equal frame ids, non-finite values, zero quaternion).
    #[error("transform {parent} → {child} rejected: {reason}")]
    BadTransform {
        /// `header.frame_id`.
        parent: String,
        /// `child_frame_id`.
        child: String,
        /// What is wrong.
        reason: String,
    },
    /// No transform mentions this frame.
    #[error("frame {0} is unknown to the TF buffer")]
    UnknownFrame(String),
    /// Both frames are known but no chain of transforms connects them.
    #[error("frames {0} and {1} are not connected")]
    NotConnected(String, String),
    /// The stamp is outside the buffered samples of a dynamic transform.
    #[error(
        "transform {parent} → {child} at {stamp_ns} ns is outside the buffered [{earliest_ns}, {latest_ns}] ns"
    )]
    Extrapolation {
        /// Parent frame of the edge.
        parent: String,
        /// Child frame of the edge.
        child: String,
        /// The stamp asked for.
        stamp_ns: i64,
        /// Oldest buffered sample.
        earliest_ns: i64,
        /// Newest buffered sample.
        latest_ns: i64,
    },
}

/// The transform from a frame to its parent: fixed, or samples over time.
#[derive(Debug, Clone)]
enum Edge {
    Static(Isometry3<f64>),
    Dynamic(VecDeque<(i64, Isometry3<f64>)>),
}

#[derive(Debug, Clone)]
struct Link {
    parent: String,
    edge: Edge,
}

/// The transforms the node has heard, keyed by child frame (each frame has one parent).
#[derive(Debug, Clone)]
pub struct TfBuffer {
    links: HashMap<String, Link>,
    cache_ns: i64,
}

impl Default for TfBuffer {
    /// A buffer keeping 10 s of dynamic transforms, as tf2's default.
    fn default() -> Self {
        Self::new(10_000_000_000)
    }
}

/// Longest parent chain followed; deeper (or cyclic) trees are reported as not connected.
const MAX_DEPTH: usize = 64;

impl TfBuffer {
    /// A buffer keeping `cache_ns` nanoseconds of each dynamic transform.
    pub fn new(cache_ns: i64) -> Self {
        Self {
            links: HashMap::new(),
            cache_ns: cache_ns.max(0),
        }
    }

    /// Stores one transform (from `/tf_static` when `is_static`, else `/tf`).
    ///
    /// A static transform replaces whatever the child had; a dynamic sample is inserted in
    /// stamp order and samples older than the cache duration behind the newest are dropped.
    pub fn insert(&mut self, t: &TransformStamped, is_static: bool) -> Result<(), TfError> {
        let parent = t.header.frame_id.trim_start_matches('/').to_string();
        let child = t.child_frame_id.trim_start_matches('/').to_string();
        let bad = |reason: String| TfError::BadTransform {
            parent: parent.clone(),
            child: child.clone(),
            reason,
        };
        if parent.is_empty() || child.is_empty() {
            return Err(bad("empty frame id".into()));
        }
        if parent == child {
            return Err(bad("a frame cannot be its own parent".into()));
        }
        let iso = isometry_from_transform(&child, &t.transform).map_err(|e| bad(e.to_string()))?;
        let stamp = t.header.stamp.as_nanos();
        if is_static {
            self.links.insert(
                child,
                Link {
                    parent,
                    edge: Edge::Static(iso),
                },
            );
            return Ok(());
        }
        // Judged against this edge's own newest sample, never the wall clock: a sample far
        // ahead would push every real one out of the cache, one far behind means the stream
        // restarted (a bag played again), so its history starts afresh.
        let newest = match self.links.get(&child) {
            Some(Link {
                parent: p,
                edge: Edge::Dynamic(samples),
            }) if *p == parent => samples.back().map(|s| s.0),
            _ => None,
        };
        let restart = match check_stamp(stamp, newest) {
            StampCheck::Refuse(why) => return Err(bad(why)),
            check => check == StampCheck::Restart,
        };
        let link = self.links.entry(child).or_insert_with(|| Link {
            parent: parent.clone(),
            edge: Edge::Dynamic(VecDeque::new()),
        });
        // A frame that changes parent, or turns from static to dynamic, starts a new history.
        if link.parent != parent || matches!(link.edge, Edge::Static(_)) {
            link.parent = parent;
            link.edge = Edge::Dynamic(VecDeque::new());
        }
        if let Edge::Dynamic(samples) = &mut link.edge {
            if restart {
                samples.clear();
            }
            let pos = samples.partition_point(|(s, _)| *s <= stamp);
            if pos > 0 && samples[pos - 1].0 == stamp {
                samples[pos - 1].1 = iso;
            } else {
                samples.insert(pos, (stamp, iso));
            }
            let newest = samples.back().map_or(stamp, |s| s.0);
            while samples
                .front()
                .is_some_and(|(s, _)| *s < newest.saturating_sub(self.cache_ns))
            {
                samples.pop_front();
            }
        }
        Ok(())
    }

    /// Whether any transform names `frame` (as child or parent).
    pub fn knows(&self, frame: &str) -> bool {
        self.links.contains_key(frame) || self.links.values().any(|l| l.parent == frame)
    }

    /// The frames from `frame` up to its root, `frame` first.
    fn chain<'a>(&'a self, frame: &'a str) -> Vec<&'a str> {
        let mut out = vec![frame];
        let mut cur = frame;
        while let Some(link) = self.links.get(cur) {
            if out.len() > MAX_DEPTH {
                break;
            }
            cur = &link.parent;
            out.push(cur);
        }
        out
    }

    /// Newest stamp at which every dynamic edge of the chains has a sample.
    fn latest_common(&self, frames: &[&str]) -> i64 {
        frames
            .iter()
            .filter_map(|f| match &self.links.get(*f)?.edge {
                Edge::Dynamic(s) => s.back().map(|b| b.0),
                Edge::Static(_) => None,
            })
            .min()
            .unwrap_or(0)
    }

    /// `parent_from_child` of the edge above `child` at `stamp`.
    fn edge_at(&self, child: &str, stamp: i64) -> Result<Isometry3<f64>, TfError> {
        let link = self
            .links
            .get(child)
            .ok_or_else(|| TfError::UnknownFrame(child.to_string()))?;
        let samples = match &link.edge {
            Edge::Static(iso) => return Ok(*iso),
            Edge::Dynamic(s) => s,
        };
        let (Some(first), Some(last)) = (samples.front(), samples.back()) else {
            return Err(TfError::UnknownFrame(child.to_string()));
        };
        if stamp < first.0 || stamp > last.0 {
            return Err(TfError::Extrapolation {
                parent: link.parent.clone(),
                child: child.to_string(),
                stamp_ns: stamp,
                earliest_ns: first.0,
                latest_ns: last.0,
            });
        }
        let i = samples.partition_point(|(s, _)| *s < stamp);
        let (t1, b) = samples[i];
        if t1 == stamp || i == 0 {
            return Ok(b);
        }
        let (t0, a) = samples[i - 1];
        let f = (stamp - t0) as f64 / (t1 - t0) as f64;
        let trans = a.translation.vector.lerp(&b.translation.vector, f);
        let rot: UnitQuaternion<f64> = a.rotation.slerp(&b.rotation, f);
        Ok(Isometry3::from_parts(Translation3::from(trans), rot))
    }

    /// `target_from_source` at `stamp_ns` (0: the newest time all edges involved have).
    pub fn lookup(
        &self,
        target: &str,
        source: &str,
        stamp_ns: i64,
    ) -> Result<Isometry3<f64>, TfError> {
        let (target, source) = (
            target.trim_start_matches('/'),
            source.trim_start_matches('/'),
        );
        for f in [target, source] {
            if !self.knows(f) {
                return Err(TfError::UnknownFrame(f.to_string()));
            }
        }
        if target == source {
            return Ok(Isometry3::identity());
        }
        let up_s = self.chain(source);
        let up_t = self.chain(target);
        let Some((i_s, i_t)) = up_s
            .iter()
            .enumerate()
            .find_map(|(i, f)| up_t.iter().position(|g| g == f).map(|j| (i, j)))
        else {
            return Err(TfError::NotConnected(target.into(), source.into()));
        };
        let edges_s = &up_s[..i_s];
        let edges_t = &up_t[..i_t];
        let stamp = if stamp_ns == 0 {
            let all: Vec<&str> = edges_s.iter().chain(edges_t).copied().collect();
            self.latest_common(&all)
        } else {
            stamp_ns
        };
        // ancestor_from_source = e(s0)·e(s1)… composed from the ancestor down.
        let mut anc_from_source = Isometry3::identity();
        for f in edges_s.iter().rev() {
            anc_from_source *= self.edge_at(f, stamp)?;
        }
        let mut anc_from_target = Isometry3::identity();
        for f in edges_t.iter().rev() {
            anc_from_target *= self.edge_at(f, stamp)?;
        }
        Ok(anc_from_target.inverse() * anc_from_source)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use genmapping_msgs::builtin_interfaces::Time;
    use genmapping_msgs::geometry_msgs::{Quaternion, Transform, Vector3};
    use genmapping_msgs::std_msgs::Header;
    use nalgebra::{Point3, Vector3 as V3};

    fn tf(parent: &str, child: &str, ns: i64, xyz: [f64; 3], yaw: f64) -> TransformStamped {
        TransformStamped {
            header: Header {
                stamp: Time::from_nanos(ns),
                frame_id: parent.into(),
            },
            child_frame_id: child.into(),
            transform: Transform {
                translation: Vector3 {
                    x: xyz[0],
                    y: xyz[1],
                    z: xyz[2],
                },
                rotation: Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: (yaw / 2.0).sin(),
                    w: (yaw / 2.0).cos(),
                },
            },
        }
    }

    const S: i64 = 1_000_000_000;

    fn buffer() -> TfBuffer {
        let mut b = TfBuffer::default();
        // Camera 1.5 m up and 1 m ahead of base_link; base_link moving east in map.
        b.insert(&tf("base_link", "cam", 0, [1.0, 0.0, 1.5], 0.0), true)
            .unwrap();
        b.insert(&tf("map", "base_link", 10 * S, [0.0, 0.0, 0.0], 0.0), false)
            .unwrap();
        b.insert(
            &tf(
                "map",
                "base_link",
                11 * S,
                [10.0, 0.0, 0.0],
                std::f64::consts::FRAC_PI_2,
            ),
            false,
        )
        .unwrap();
        b
    }

    #[test]
    fn a_sample_far_ahead_is_refused_and_a_jump_back_restarts_the_edge() {
        let mut b = buffer();
        let ahead = tf("map", "base_link", 400 * 86_400 * S, [5.0, 0.0, 0.0], 0.0);
        let err = b.insert(&ahead, false).unwrap_err();
        assert!(err.to_string().contains("ahead"), "{err}");
        // The real samples are still there.
        let at = b.lookup("map", "base_link", 10 * S + S / 2).unwrap();
        assert!((at.translation.vector.x - 5.0).abs() < 1e-9);
        let mut before_epoch = tf("map", "base_link", 0, [0.0; 3], 0.0);
        before_epoch.header.stamp = Time {
            sec: -1,
            nanosec: 0,
        };
        assert!(b.insert(&before_epoch, false).is_err());
        // A drive that had reached 1000 s played again from its start: a fresh history.
        let mut b = TfBuffer::default();
        b.insert(
            &tf("map", "base_link", 1000 * S, [1.0, 0.0, 0.0], 0.0),
            false,
        )
        .unwrap();
        b.insert(&tf("map", "base_link", 2 * S, [7.0, 0.0, 0.0], 0.0), false)
            .unwrap();
        let at = b.lookup("map", "base_link", 2 * S).unwrap();
        assert!((at.translation.vector.x - 7.0).abs() < 1e-9);
    }

    #[test]
    fn static_chain_and_its_inverse() {
        let b = buffer();
        let base_from_cam = b.lookup("base_link", "cam", 0).unwrap();
        let p = base_from_cam * Point3::origin();
        assert!((p - Point3::new(1.0, 0.0, 1.5)).norm() < 1e-12);
        let cam_from_base = b.lookup("cam", "base_link", 0).unwrap();
        assert!((cam_from_base * p).coords.norm() < 1e-12);
    }

    #[test]
    fn dynamic_transforms_interpolate_between_samples() {
        let b = buffer();
        // Halfway: 5 m east, heading 45°; the camera (1 m ahead) is at 5 + cos45°, sin45°.
        let m = b.lookup("map", "cam", 10 * S + S / 2).unwrap();
        let p = m * Point3::origin();
        let h = std::f64::consts::FRAC_PI_4;
        assert!(
            (p - Point3::new(5.0 + h.cos(), h.sin(), 1.5)).norm() < 1e-9,
            "{p}"
        );
        let fwd = m.rotation * V3::x();
        assert!((fwd - V3::new(h.cos(), h.sin(), 0.0)).norm() < 1e-9);
        // Stamp 0: the newest common time, here the last sample.
        let latest = b.lookup("map", "base_link", 0).unwrap();
        assert!((latest.translation.vector.x - 10.0).abs() < 1e-12);
    }

    #[test]
    fn outside_the_buffer_is_an_error_not_an_extrapolation() {
        let b = buffer();
        let e = b.lookup("map", "cam", 12 * S).unwrap_err();
        assert!(matches!(e, TfError::Extrapolation { latest_ns, .. } if latest_ns == 11 * S));
        assert!(b.lookup("map", "cam", 9 * S).is_err());
    }

    #[test]
    fn unknown_and_unconnected_frames_are_named() {
        let mut b = buffer();
        assert_eq!(
            b.lookup("map", "lidar", 0).unwrap_err(),
            TfError::UnknownFrame("lidar".into())
        );
        b.insert(&tf("odom", "gps", 0, [0.0; 3], 0.0), true)
            .unwrap();
        assert!(matches!(
            b.lookup("map", "gps", 0),
            Err(TfError::NotConnected(..))
        ));
    }

    #[test]
    fn bad_transforms_are_rejected() {
        let mut b = TfBuffer::default();
        let mut t = tf("base_link", "cam", 0, [f64::NAN, 0.0, 0.0], 0.0);
        assert!(matches!(
            b.insert(&t, true),
            Err(TfError::BadTransform { .. })
        ));
        t = tf("base_link", "base_link", 0, [0.0; 3], 0.0);
        assert!(b.insert(&t, true).is_err());
        t = tf("", "cam", 0, [0.0; 3], 0.0);
        assert!(b.insert(&t, true).is_err());
        t = tf("base_link", "cam", 0, [0.0; 3], 0.0);
        t.transform.rotation = Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        };
        assert!(b.insert(&t, true).is_err());
    }

    #[test]
    fn old_samples_leave_the_cache_and_recalibration_replaces_static() {
        let mut b = TfBuffer::new(2 * S);
        for k in 0..10 {
            b.insert(
                &tf("map", "base_link", k * S, [k as f64, 0.0, 0.0], 0.0),
                false,
            )
            .unwrap();
        }
        assert!(b.lookup("map", "base_link", 7 * S).is_ok());
        assert!(b.lookup("map", "base_link", 6 * S).is_err());
        // A new static transform for the camera replaces the old one at once.
        b.insert(&tf("base_link", "cam", 0, [1.0, 0.0, 1.5], 0.0), true)
            .unwrap();
        b.insert(&tf("base_link", "cam", 0, [1.2, 0.0, 1.5], 0.1), true)
            .unwrap();
        let t = b.lookup("base_link", "cam", 0).unwrap();
        assert!((t.translation.vector.x - 1.2).abs() < 1e-12);
    }
}
