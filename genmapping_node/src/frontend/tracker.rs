//! Stable element ids: each frame's elements are associated with the previous frame's by class
//! and Chamfer distance, so an element keeps its id (and its rviz marker) while it persists,
//! and ids that find no successor are reported as vanished (their markers get DELETE).

use crate::classes::ElementClass;
use crate::geometry::polyline::{chamfer_distance, resample};
use crate::vectorize::VectorElement;

/// Points each polyline is resampled to before comparing (enough for metre-level matching).
const RESAMPLE: usize = 20;

/// Default largest Chamfer distance at which two elements count as the same, metres.
pub const DEFAULT_MATCH_DISTANCE_M: f64 = 2.0;

#[derive(Debug, Clone)]
struct Track {
    id: u32,
    class: ElementClass,
    samples: Vec<[f64; 2]>,
}

/// The ids of one frame's elements.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Assignment {
    /// One id per element, in element order.
    pub ids: Vec<u32>,
    /// `(class, id)` of previous elements with no successor in this frame.
    pub vanished: Vec<(ElementClass, u32)>,
}

/// Associates elements frame to frame.
#[derive(Debug, Clone)]
pub struct ElementTracker {
    tracks: Vec<Track>,
    next_id: u32,
    max_distance_m: f64,
}

impl Default for ElementTracker {
    fn default() -> Self {
        Self::new(DEFAULT_MATCH_DISTANCE_M)
    }
}

impl ElementTracker {
    /// A tracker matching elements up to `max_distance_m` apart.
    pub fn new(max_distance_m: f64) -> Self {
        Self {
            tracks: Vec::new(),
            next_id: 1,
            max_distance_m,
        }
    }

    /// Gives this frame's elements their ids and reports the ids that vanished.
    pub fn assign(&mut self, elements: &[VectorElement]) -> Assignment {
        let samples: Vec<Vec<[f64; 2]>> = elements
            .iter()
            .map(|e| resample(&e.points, e.closed, RESAMPLE))
            .collect();
        // Every same-class pair within reach, closest first: greedy one-to-one matching.
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for (i, e) in elements.iter().enumerate() {
            for (j, t) in self.tracks.iter().enumerate() {
                if t.class != e.class || samples[i].is_empty() || t.samples.is_empty() {
                    continue;
                }
                let d = chamfer_distance(&samples[i], &t.samples);
                if d.is_finite() && d <= self.max_distance_m {
                    pairs.push((d, i, j));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut ids: Vec<Option<u32>> = vec![None; elements.len()];
        let mut used = vec![false; self.tracks.len()];
        for (_, i, j) in pairs {
            if ids[i].is_none() && !used[j] {
                ids[i] = Some(self.tracks[j].id);
                used[j] = true;
            }
        }
        let vanished = self
            .tracks
            .iter()
            .zip(&used)
            .filter(|(_, u)| !**u)
            .map(|(t, _)| (t.class, t.id))
            .collect();
        let ids: Vec<u32> = ids
            .into_iter()
            .map(|id| {
                id.unwrap_or_else(|| {
                    let id = self.next_id;
                    // Ids are i32 in a Marker: wrap before that, skipping 0.
                    self.next_id = if self.next_id >= i32::MAX as u32 {
                        1
                    } else {
                        self.next_id + 1
                    };
                    id
                })
            })
            .collect();
        self.tracks = elements
            .iter()
            .zip(samples)
            .zip(&ids)
            .map(|((e, s), &id)| Track {
                id,
                class: e.class,
                samples: s,
            })
            .collect();
        Assignment { ids, vanished }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(class: ElementClass, y: f64, x0: f64) -> VectorElement {
        VectorElement {
            class,
            points: vec![[x0, y], [x0 + 20.0, y]],
            closed: false,
            confidence: 0.9,
        }
    }

    #[test]
    fn persisting_elements_keep_their_ids_and_vanished_ones_are_reported() {
        let mut t = ElementTracker::default();
        let a = t.assign(&[
            line(ElementClass::Divider, 1.75, -10.0),
            line(ElementClass::Boundary, -5.0, -10.0),
        ]);
        assert_eq!(a.ids, vec![1, 2]);
        assert!(a.vanished.is_empty());
        // The car moved 1 m: same lines, shifted back; a new crossing line appears; order swapped.
        let b = t.assign(&[
            line(ElementClass::Boundary, -5.0, -11.0),
            line(ElementClass::PedCrossing, 8.0, 0.0),
            line(ElementClass::Divider, 1.75, -11.0),
        ]);
        assert_eq!(b.ids, vec![2, 3, 1]);
        assert!(b.vanished.is_empty());
        // The divider is gone; the boundary stays.
        let c = t.assign(&[line(ElementClass::Boundary, -5.0, -12.0)]);
        assert_eq!(c.ids, vec![2]);
        let mut gone = c.vanished.clone();
        gone.sort();
        assert_eq!(
            gone,
            vec![(ElementClass::Divider, 1), (ElementClass::PedCrossing, 3)]
        );
    }

    #[test]
    fn far_or_other_class_elements_get_new_ids() {
        let mut t = ElementTracker::default();
        t.assign(&[line(ElementClass::Divider, 0.0, 0.0)]);
        // Same place, other class: a new element.
        let a = t.assign(&[line(ElementClass::Boundary, 0.0, 0.0)]);
        assert_eq!(
            (a.ids.clone(), a.vanished.clone()),
            (vec![2], vec![(ElementClass::Divider, 1)])
        );
        // Same class, 5 m to the side: beyond the match distance.
        let b = t.assign(&[line(ElementClass::Boundary, 5.0, 0.0)]);
        assert_eq!(
            (b.ids.clone(), b.vanished.clone()),
            (vec![3], vec![(ElementClass::Boundary, 2)])
        );
        // An empty frame reports everything as vanished.
        assert_eq!(t.assign(&[]).vanished, vec![(ElementClass::Boundary, 3)]);
    }
}
