//! The GPS course as a heading fallback: the bearing between fixes once the vehicle has moved
//! far enough that GPS noise no longer dominates (docs/DESIGN.md, Frames: ≥ 2 m by default).

use crate::osm::LatLon;
use crate::osm::geodesy::EnuFrame;

/// Tracks the course over ground from successive fixes.
#[derive(Debug, Clone)]
pub struct CourseTracker {
    min_distance_m: f64,
    anchor: Option<LatLon>,
    course: Option<f64>,
}

impl CourseTracker {
    /// A tracker that trusts a course once fixes are `min_distance_m` apart.
    pub fn new(min_distance_m: f64) -> Self {
        Self {
            min_distance_m,
            anchor: None,
            course: None,
        }
    }

    /// Adds a fix; invalid fixes are ignored.
    pub fn push(&mut self, fix: LatLon) {
        if !fix.is_valid() {
            return;
        }
        let Some(anchor) = self.anchor else {
            self.anchor = Some(fix);
            return;
        };
        let enu = EnuFrame::at(anchor).to_enu(fix);
        if enu.x.hypot(enu.y) >= self.min_distance_m {
            // ENU yaw: counter-clockwise from east (REP-103), as the heading frame's.
            self.course = Some(enu.y.atan2(enu.x));
            self.anchor = Some(fix);
        }
    }

    /// The latest trusted course, radians counter-clockwise from east.
    pub fn course(&self) -> Option<f64> {
        self.course
    }

    /// Changes the distance needed (parameter update); the course so far is kept.
    pub fn set_min_distance(&mut self, min_distance_m: f64) {
        self.min_distance_m = min_distance_m;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn course_appears_after_the_minimum_distance() {
        let mut t = CourseTracker::new(2.0);
        let origin = LatLon::new(60.0, 25.0);
        t.push(origin);
        assert_eq!(t.course(), None);
        // 1 m north: not yet.
        let frame = EnuFrame::at(origin);
        let at = |e: f64, n: f64| {
            let (lat, lon, _) = frame.to_geodetic(&nalgebra::Vector3::new(e, n, 0.0));
            LatLon::new(lat, lon)
        };
        t.push(at(0.0, 1.0));
        assert_eq!(t.course(), None);
        // 3 m north: heading north, π/2 from east.
        t.push(at(0.0, 3.0));
        let c = t.course().unwrap();
        assert!((c - std::f64::consts::FRAC_PI_2).abs() < 1e-3, "{c}");
        // Then 3 m west of there: π.
        t.push(at(-3.0, 3.0));
        let c = t.course().unwrap();
        assert!((c.abs() - std::f64::consts::PI).abs() < 1e-3, "{c}");
        // An invalid fix changes nothing.
        t.push(LatLon::new(f64::NAN, 0.0));
        assert_eq!(t.course(), Some(c));
    }
}
