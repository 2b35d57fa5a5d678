//! The metrics themselves: accumulated over a whole split, reported per class and as means.

use crate::geometry::polyline::{chamfer_distance, resample};
use crate::vectorize::VectorElement;

/// Chamfer thresholds of the vector AP, metres.
pub const AP_THRESHOLDS_M: [f64; 3] = [0.5, 1.0, 1.5];

/// Points per polyline before the Chamfer distance.
const RESAMPLE_POINTS: usize = 100;

/// Sums of intersections and unions per class over many frames.
#[derive(Debug, Clone, PartialEq)]
pub struct IouAccumulator {
    intersection: [u64; 3],
    union: [u64; 3],
    frames: usize,
    labelled: [bool; 3],
    /// Classes some added frame labelled (so were counted at all).
    counted: [bool; 3],
}

impl Default for IouAccumulator {
    fn default() -> Self {
        Self {
            intersection: [0; 3],
            union: [0; 3],
            frames: 0,
            labelled: [true; 3],
            counted: [false; 3],
        }
    }
}

/// IoU per class and their mean, fractions in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IouReport {
    /// IoU of divider, ped_crossing, boundary (`NaN` for a class absent from both, or not
    /// labelled by the ground truth).
    pub iou: [f64; 3],
    /// Mean over the labelled classes (classes absent from both prediction and truth are left
    /// out).
    pub miou: f64,
    /// Frames accumulated.
    pub frames: usize,
    /// Which classes the ground truth labels (the others are `n/a`, never 0).
    pub labelled: [bool; 3],
    /// Cells in the intersection and in the union per class, summed over the frames: what
    /// pools the IoU of several datasets (Σ intersection / Σ union).
    pub cells: [(u64, u64); 3],
}

/// A score as a table cell: `digits` decimals, or `n/a` for no score (`NaN`: a class the ground
/// truth does not label, or that neither truth nor prediction has).
pub fn score_cell(v: f64, digits: usize) -> String {
    if v.is_nan() {
        "n/a".into()
    } else {
        format!("{v:.digits$}")
    }
}

impl IouReport {
    /// The IoU of class `k` (0: divider) as a table cell: three decimals, or `n/a`.
    pub fn cell(&self, k: usize) -> String {
        score_cell(self.iou.get(k).copied().unwrap_or(f64::NAN), 3)
    }
}

impl IouAccumulator {
    /// An empty accumulator.
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty accumulator for ground truth that labels only the classes marked in
    /// `labelled` (divider, ped_crossing, boundary): the others are never counted.
    pub fn with_labelled(labelled: [bool; 3]) -> Self {
        Self {
            labelled,
            ..Self::default()
        }
    }

    /// Adds one frame: predicted and true class maps (0–3 per cell), same layout and length.
    /// `valid` (if given) restricts the count to cells some camera sees; truth cells that are
    /// no class id (the datasets' unlabelled 255) are left out.
    pub fn add(&mut self, pred: &[u8], truth: &[u8], valid: Option<&[bool]>) {
        self.count(pred, truth, valid, self.labelled);
    }

    /// Adds one frame whose ground truth labels only the classes marked in `labelled`: the
    /// others are not counted for it. A class no added frame labels reports `NaN`.
    pub fn add_labelled(&mut self, pred: &[u8], truth: &[u8], labelled: [bool; 3]) {
        let classes = [0, 1, 2].map(|k| self.labelled[k] && labelled[k]);
        self.count(pred, truth, None, classes);
    }

    fn count(&mut self, pred: &[u8], truth: &[u8], valid: Option<&[bool]>, classes: [bool; 3]) {
        for (i, (&p, &t)) in pred.iter().zip(truth).enumerate() {
            if t > 3 || valid.is_some_and(|v| !v.get(i).copied().unwrap_or(false)) {
                continue;
            }
            for c in 1..=3u8 {
                let k = c as usize - 1;
                if !classes[k] {
                    continue;
                }
                let (a, b) = (p == c, t == c);
                self.intersection[k] += u64::from(a && b);
                self.union[k] += u64::from(a || b);
            }
        }
        for (seen, now) in self.counted.iter_mut().zip(classes) {
            *seen |= now;
        }
        self.frames += 1;
    }

    /// Which classes the report scores: those labelled, and counted in some frame once any
    /// frame is in.
    fn scored(&self) -> [bool; 3] {
        [0, 1, 2].map(|k| self.labelled[k] && (self.frames == 0 || self.counted[k]))
    }

    /// The IoU so far.
    pub fn report(&self) -> IouReport {
        let scored = self.scored();
        let iou: [f64; 3] = std::array::from_fn(|k| {
            if self.union[k] == 0 || !scored[k] {
                f64::NAN
            } else {
                self.intersection[k] as f64 / self.union[k] as f64
            }
        });
        let present: Vec<f64> = iou.iter().copied().filter(|v| !v.is_nan()).collect();
        let miou = if present.is_empty() {
            0.0
        } else {
            present.iter().sum::<f64>() / present.len() as f64
        };
        IouReport {
            iou,
            miou,
            frames: self.frames,
            labelled: scored,
            cells: std::array::from_fn(|k| (self.intersection[k], self.union[k])),
        }
    }
}

/// One prediction waiting for matching: its frame, score and resampled points.
#[derive(Debug, Clone)]
struct Scored {
    frame: usize,
    score: f32,
    points: Vec<[f64; 2]>,
}

/// Collects predictions and ground truth of many frames for the Chamfer AP.
#[derive(Debug, Clone)]
pub struct ApEvaluator {
    preds: [Vec<Scored>; 3],
    truth: [Vec<Vec<Vec<[f64; 2]>>>; 3],
    frames: usize,
    labelled: [bool; 3],
}

impl Default for ApEvaluator {
    fn default() -> Self {
        Self {
            preds: Default::default(),
            truth: Default::default(),
            frames: 0,
            labelled: [true; 3],
        }
    }
}

/// AP per class and threshold, and their mean.
#[derive(Debug, Clone, PartialEq)]
pub struct ApReport {
    /// `ap[class][threshold]`, classes as [`ELEMENT_CLASS_NAMES`](crate::classes::ELEMENT_CLASS_NAMES), thresholds as [`AP_THRESHOLDS_M`].
    pub ap: [[f64; 3]; 3],
    /// AP per class, the mean over the thresholds (`NaN`: the class is not labelled).
    pub class_ap: [f64; 3],
    /// Mean over classes and thresholds.
    pub map: f64,
}

impl ApEvaluator {
    /// An empty evaluator.
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty evaluator for ground truth that labels only the classes marked in `labelled`;
    /// the others report `NaN` (n/a) and stay out of the mean.
    pub fn with_labelled(labelled: [bool; 3]) -> Self {
        Self {
            labelled,
            ..Self::default()
        }
    }

    /// Adds one frame's predicted and true elements (metres, same frame).
    pub fn add(&mut self, pred: &[VectorElement], truth: &[VectorElement]) {
        let frame = self.frames;
        for t in &mut self.truth {
            t.push(Vec::new());
        }
        for e in truth {
            self.truth[e.class.index()][frame].push(resample(&e.points, e.closed, RESAMPLE_POINTS));
        }
        for e in pred {
            self.preds[e.class.index()].push(Scored {
                frame,
                score: e.confidence,
                points: resample(&e.points, e.closed, RESAMPLE_POINTS),
            });
        }
        self.frames += 1;
    }

    /// The AP so far (a class with no ground truth scores 0).
    pub fn report(&self) -> ApReport {
        let mut ap = [[0.0; 3]; 3];
        for (c, ap_c) in ap.iter_mut().enumerate() {
            let mut preds: Vec<&Scored> = self.preds[c].iter().collect();
            // Greedy matching in descending score, as MapTR.
            preds.sort_by(|a, b| b.score.total_cmp(&a.score));
            let n_truth: usize = self.truth[c].iter().map(Vec::len).sum();
            for (ti, &thr) in AP_THRESHOLDS_M.iter().enumerate() {
                let mut used: Vec<Vec<bool>> =
                    self.truth[c].iter().map(|f| vec![false; f.len()]).collect();
                let mut tp = Vec::with_capacity(preds.len());
                for p in &preds {
                    let best = self.truth[c][p.frame]
                        .iter()
                        .enumerate()
                        .filter(|(k, _)| !used[p.frame][*k])
                        .map(|(k, g)| (k, chamfer_distance(&p.points, g)))
                        .min_by(|a, b| a.1.total_cmp(&b.1));
                    match best {
                        Some((k, d)) if d <= thr => {
                            used[p.frame][k] = true;
                            tp.push(true);
                        }
                        _ => tp.push(false),
                    }
                }
                ap_c[ti] = average_precision(&tp, n_truth);
            }
        }
        let class_ap: [f64; 3] = std::array::from_fn(|c| {
            if self.labelled[c] {
                ap[c].iter().sum::<f64>() / 3.0
            } else {
                f64::NAN
            }
        });
        let kept: Vec<f64> = class_ap.iter().copied().filter(|v| !v.is_nan()).collect();
        ApReport {
            map: if kept.is_empty() {
                f64::NAN
            } else {
                kept.iter().sum::<f64>() / kept.len() as f64
            },
            ap,
            class_ap,
        }
    }
}

/// Area under the precision–recall curve with the precision envelope (all-point interpolation).
fn average_precision(tp: &[bool], n_truth: usize) -> f64 {
    if n_truth == 0 {
        return 0.0;
    }
    let mut recall = Vec::with_capacity(tp.len());
    let mut precision = Vec::with_capacity(tp.len());
    let (mut hits, mut seen) = (0usize, 0usize);
    for &t in tp {
        seen += 1;
        hits += usize::from(t);
        recall.push(hits as f64 / n_truth as f64);
        precision.push(hits as f64 / seen as f64);
    }
    // Envelope: precision at recall r is the best precision at any recall ≥ r.
    for i in (0..precision.len().saturating_sub(1)).rev() {
        precision[i] = precision[i].max(precision[i + 1]);
    }
    let mut area = 0.0;
    let mut prev_r = 0.0;
    for (r, p) in recall.iter().zip(&precision) {
        area += (r - prev_r) * p;
        prev_r = *r;
    }
    area
}

/// Latency statistics over a run's frames, milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Latency {
    /// Median.
    pub median_ms: f64,
    /// 95th percentile (nearest rank).
    pub p95_ms: f64,
}

impl Latency {
    /// Median and p95 of `samples` (empty: zeros).
    pub fn of(samples: &[f64]) -> Self {
        let mut s: Vec<f64> = samples.iter().copied().filter(|v| v.is_finite()).collect();
        if s.is_empty() {
            return Self::default();
        }
        s.sort_by(f64::total_cmp);
        let rank = |q: f64| s[((q * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1];
        Self {
            median_ms: rank(0.5),
            p95_ms: rank(0.95),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::classes::ElementClass;

    #[test]
    fn classes_count_only_in_frames_that_label_them() {
        let mut acc = IouAccumulator::new();
        // Frame 1 labels boundary only: its predicted divider is not a false positive.
        acc.add_labelled(&[1, 3, 0, 3], &[0, 3, 0, 0], [false, false, true]);
        // Frame 2 labels divider and boundary; one unlabelled cell (255) is left out.
        acc.add_labelled(&[1, 0, 3, 1], &[1, 0, 3, 255], [true, false, true]);
        let r = acc.report();
        assert_eq!(r.iou[0], 1.0, "divider counted in frame 2 only");
        assert!(
            r.iou[1].is_nan() && !r.labelled[1],
            "no frame labels ped_crossing"
        );
        assert!((r.iou[2] - 2.0 / 3.0).abs() < 1e-12, "{:?}", r.iou);
        assert!((r.miou - (1.0 + 2.0 / 3.0) / 2.0).abs() < 1e-12);
        assert_eq!(r.cell(1), "n/a");
    }

    fn line(class: ElementClass, y: f64, score: f32) -> VectorElement {
        VectorElement {
            class,
            points: vec![[-20.0, y], [20.0, y]],
            closed: false,
            confidence: score,
        }
    }

    #[test]
    fn iou_sums_over_the_split() {
        let mut acc = IouAccumulator::new();
        // Frame 1: divider predicted on 2 cells, true on 3, overlapping on 2.
        acc.add(&[1, 1, 0, 0], &[1, 1, 1, 0], None);
        // Frame 2: a boundary exactly right, a divider missed.
        acc.add(&[3, 0, 0, 0], &[3, 1, 0, 0], None);
        let r = acc.report();
        assert_eq!(r.frames, 2);
        assert!((r.iou[0] - 2.0 / 4.0).abs() < 1e-12, "{:?}", r.iou);
        assert!(r.iou[1].is_nan());
        assert!((r.iou[2] - 1.0).abs() < 1e-12);
        assert!((r.miou - 0.75).abs() < 1e-12);
        // The sums behind them, which pool several datasets.
        assert_eq!(r.cells, [(2, 4), (0, 0), (1, 1)]);
        // Cells outside the valid mask do not count.
        let mut acc = IouAccumulator::new();
        acc.add(&[1, 0], &[1, 1], Some(&[true, false]));
        assert!((acc.report().iou[0] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn ap_matches_greedily_by_score_at_each_threshold() {
        let mut ev = ApEvaluator::new();
        // Truth: two dividers at y = 0 and y = 5. Predictions: one 0.3 m off (high score), one
        // 1.2 m off (lower score), one false positive far away (lowest).
        ev.add(
            &[
                line(ElementClass::Divider, 0.3, 0.9),
                line(ElementClass::Divider, 6.2, 0.6),
                line(ElementClass::Divider, -12.0, 0.3),
            ],
            &[
                line(ElementClass::Divider, 0.0, 1.0),
                line(ElementClass::Divider, 5.0, 1.0),
            ],
        );
        let r = ev.report();
        // At 0.5 m: 1 TP of 2 truths first → AP 0.5. At 1.0 m: same. At 1.5 m: both → 1.0.
        assert!((r.ap[0][0] - 0.5).abs() < 1e-12, "{:?}", r.ap[0]);
        assert!((r.ap[0][1] - 0.5).abs() < 1e-12);
        assert!((r.ap[0][2] - 1.0).abs() < 1e-12);
        assert!((r.class_ap[0] - 2.0 / 3.0).abs() < 1e-12);
        // Classes without truth score 0.
        assert_eq!(r.class_ap[1], 0.0);
        assert!((r.map - 2.0 / 9.0).abs() < 1e-12);
        // A false positive ranked first lowers the AP.
        let mut ev = ApEvaluator::new();
        ev.add(
            &[
                line(ElementClass::Divider, -12.0, 0.99),
                line(ElementClass::Divider, 0.0, 0.5),
            ],
            &[line(ElementClass::Divider, 0.0, 1.0)],
        );
        assert!((ev.report().ap[0][0] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn latency_is_the_nearest_rank_median_and_p95() {
        let samples: Vec<f64> = (1..=20).map(f64::from).collect();
        let l = Latency::of(&samples);
        assert_eq!((l.median_ms, l.p95_ms), (10.0, 19.0));
        assert_eq!(Latency::of(&[]), Latency::default());
        assert_eq!(Latency::of(&[f64::NAN, 3.0]).median_ms, 3.0);
    }
}
