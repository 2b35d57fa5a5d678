//! WGS84 geodesy: geodetic ↔ ECEF, the local ENU tangent plane at a fix, and ENU ↔ ego.
//!
//! Everything here is exact on the ellipsoid (no spherical or equirectangular shortcut), so the
//! prior stays right at any latitude and for any extract size.

use nalgebra::{Matrix3, Vector3};

/// WGS84 semi-major axis in metres.
pub const WGS84_A: f64 = 6_378_137.0;
/// WGS84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// WGS84 first eccentricity squared, `f · (2 − f)`.
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);

/// A WGS84 position in degrees (ellipsoidal height 0: OSM has no altitude).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatLon {
    /// Latitude in degrees, north positive.
    pub lat_deg: f64,
    /// Longitude in degrees, east positive.
    pub lon_deg: f64,
}

impl LatLon {
    /// A position from latitude and longitude in degrees.
    pub const fn new(lat_deg: f64, lon_deg: f64) -> Self {
        Self { lat_deg, lon_deg }
    }

    /// Whether both coordinates are finite and the latitude lies in [−90, 90].
    pub fn is_valid(&self) -> bool {
        self.lat_deg.is_finite() && self.lon_deg.is_finite() && self.lat_deg.abs() <= 90.0
    }

    /// This position in ECEF metres at ellipsoidal height 0.
    pub fn to_ecef(&self) -> Vector3<f64> {
        geodetic_to_ecef(self.lat_deg, self.lon_deg, 0.0)
    }
}

/// Geodetic (latitude, longitude in degrees, ellipsoidal height in metres) → ECEF metres.
pub fn geodetic_to_ecef(lat_deg: f64, lon_deg: f64, h: f64) -> Vector3<f64> {
    let (sin_lat, cos_lat) = lat_deg.to_radians().sin_cos();
    let (sin_lon, cos_lon) = lon_deg.to_radians().sin_cos();
    // Prime vertical radius of curvature.
    let n = WGS84_A / (1.0 - WGS84_E2 * sin_lat * sin_lat).sqrt();
    Vector3::new(
        (n + h) * cos_lat * cos_lon,
        (n + h) * cos_lat * sin_lon,
        (n * (1.0 - WGS84_E2) + h) * sin_lat,
    )
}

/// ECEF metres → geodetic (latitude, longitude in degrees, ellipsoidal height in metres).
///
/// Fixed-point iteration on the latitude; converges to sub-micrometre within a few steps for
/// any point near the surface, poles included.
pub fn ecef_to_geodetic(p: &Vector3<f64>) -> (f64, f64, f64) {
    let lon = p.y.atan2(p.x);
    let r = p.x.hypot(p.y);
    // Start from the latitude of a point on the ellipsoid's axis-scaled sphere.
    let mut lat = p.z.atan2(r * (1.0 - WGS84_E2));
    for _ in 0..20 {
        let sin_lat = lat.sin();
        let n = WGS84_A / (1.0 - WGS84_E2 * sin_lat * sin_lat).sqrt();
        let next = (p.z + WGS84_E2 * n * sin_lat).atan2(r);
        let done = (next - lat).abs() < 1e-15;
        lat = next;
        if done {
            break;
        }
    }
    let (sin_lat, cos_lat) = lat.sin_cos();
    // This form of the height is well conditioned at the poles too (no division by cos).
    let h = r * cos_lat + p.z * sin_lat - WGS84_A * (1.0 - WGS84_E2 * sin_lat * sin_lat).sqrt();
    (lat.to_degrees(), lon.to_degrees(), h)
}

/// The local East-North-Up tangent plane at a geodetic origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnuFrame {
    /// The origin in ECEF metres.
    origin: Vector3<f64>,
    /// Rows are the east, north and up unit vectors in ECEF.
    rot: Matrix3<f64>,
}

impl EnuFrame {
    /// The ENU frame whose origin is at `origin` (ellipsoidal height 0).
    pub fn at(origin: LatLon) -> Self {
        let (sin_lat, cos_lat) = origin.lat_deg.to_radians().sin_cos();
        let (sin_lon, cos_lon) = origin.lon_deg.to_radians().sin_cos();
        #[rustfmt::skip]
        let rot = Matrix3::new(
            -sin_lon,            cos_lon,            0.0,
            -sin_lat * cos_lon, -sin_lat * sin_lon, cos_lat,
            cos_lat * cos_lon,   cos_lat * sin_lon,  sin_lat,
        );
        Self {
            origin: origin.to_ecef(),
            rot,
        }
    }

    /// The origin of the frame in ECEF metres.
    pub fn origin_ecef(&self) -> Vector3<f64> {
        self.origin
    }

    /// The rotation ECEF → ENU (rows: east, north, up).
    pub fn rotation(&self) -> Matrix3<f64> {
        self.rot
    }

    /// An ECEF point in this frame as (east, north, up) metres.
    pub fn ecef_to_enu(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rot * (p - self.origin)
    }

    /// A point of this frame (east, north, up metres) in ECEF.
    pub fn enu_to_ecef(&self, enu: &Vector3<f64>) -> Vector3<f64> {
        self.origin + self.rot.transpose() * enu
    }

    /// A WGS84 position (height 0) in this frame as (east, north, up) metres.
    pub fn to_enu(&self, p: LatLon) -> Vector3<f64> {
        self.ecef_to_enu(&p.to_ecef())
    }

    /// A point of this frame (east, north, up metres) as WGS84 degrees and ellipsoidal height.
    pub fn to_geodetic(&self, enu: &Vector3<f64>) -> (f64, f64, f64) {
        ecef_to_geodetic(&self.enu_to_ecef(enu))
    }
}

/// ENU (east, north) → ego (x forward, y left) for `yaw`, the heading of x counter-clockwise
/// from east (REP-103).
pub fn enu_to_ego(east: f64, north: f64, yaw_rad: f64) -> (f64, f64) {
    let (s, c) = yaw_rad.sin_cos();
    (c * east + s * north, -s * east + c * north)
}

/// Ego (x forward, y left) → ENU (east, north) for `yaw` counter-clockwise from east.
pub fn ego_to_enu(x: f64, y: f64, yaw_rad: f64) -> (f64, f64) {
    let (s, c) = yaw_rad.sin_cos();
    (c * x - s * y, s * x + c * y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn a_thousandth_of_a_degree_north_is_about_111_m() {
        let fix = LatLon::new(60.0, 25.0);
        let f = EnuFrame::at(fix);
        let p = f.to_enu(LatLon::new(60.001, 25.0));
        // The meridian arc of 0.001° at 60° N is 111.41 m on WGS84 (111.2 m on a sphere).
        assert_abs_diff_eq!(p.y, 111.2, epsilon = 0.5);
        assert_abs_diff_eq!(p.x, 0.0, epsilon = 1e-6);
        // Up is the curvature drop, d² / 2R ≈ 1 mm.
        assert!(p.z < 0.0 && p.z > -0.01);
        // The exact WGS84 meridian radius of curvature at 60° gives 111.4129 m per 0.001°.
        let m = WGS84_A * (1.0 - WGS84_E2)
            / (1.0 - WGS84_E2 * 60f64.to_radians().sin().powi(2)).powf(1.5);
        assert_abs_diff_eq!(p.y, m * 0.001f64.to_radians(), epsilon = 1e-3);
    }

    #[test]
    fn east_offset_scales_with_cos_lat() {
        for lat in [0.0, 30.0, 60.0, 60.17] {
            let f = EnuFrame::at(LatLon::new(lat, 24.9));
            let p = f.to_enu(LatLon::new(lat, 24.901));
            let expected = 111.32 * f64::cos(lat.to_radians()); // metres per 0.001°
            // 0.5 % for the ellipsoid's prime-vertical radius vs the sphere's 111.32 km/°.
            assert!(
                (p.x - expected).abs() < 0.005 * expected + 0.01,
                "lat {lat}: {} vs {expected}",
                p.x
            );
            assert!(p.y.abs() < 0.01, "north drift {}", p.y);
        }
    }

    #[test]
    fn round_trips() {
        for &(lat, lon, h) in &[
            (60.1699, 24.9384, 0.0),
            (-33.9, 151.2, 120.0),
            (89.999, -10.0, 5.0),
            (0.0, 179.9, -30.0),
        ] {
            let p = geodetic_to_ecef(lat, lon, h);
            let (la, lo, hh) = ecef_to_geodetic(&p);
            assert_abs_diff_eq!(la, lat, epsilon = 1e-10);
            assert_abs_diff_eq!(lo, lon, epsilon = 1e-10);
            assert_abs_diff_eq!(hh, h, epsilon = 1e-6);
        }
        let f = EnuFrame::at(LatLon::new(60.1699, 24.9384));
        let enu = Vector3::new(123.4, -56.7, 0.0);
        let (la, lo, h) = f.to_geodetic(&enu);
        let back = f.to_enu(LatLon::new(la, lo));
        assert_abs_diff_eq!(back.x, enu.x, epsilon = 1e-6);
        assert_abs_diff_eq!(back.y, enu.y, epsilon = 1e-6);
        // The tangent plane rises above the ellipsoid by d² / 2R (R between the polar and
        // equatorial radii of curvature): 1.4 mm at 136 m.
        let d2 = enu.norm_squared();
        assert!(
            h > d2 / (2.0 * 6.40e6) && h < d2 / (2.0 * 6.33e6),
            "h = {h}"
        );
    }

    #[test]
    fn yaw_rotation_on_hand_computed_points() {
        // Heading east: ego x is east, ego y is north.
        let (x, y) = enu_to_ego(10.0, 2.0, 0.0);
        assert_abs_diff_eq!(x, 10.0, epsilon = 1e-12);
        assert_abs_diff_eq!(y, 2.0, epsilon = 1e-12);
        // Heading north: a point 10 m north is 10 m ahead; a point 2 m east is 2 m to the right.
        let (x, y) = enu_to_ego(2.0, 10.0, 90f64.to_radians());
        assert_abs_diff_eq!(x, 10.0, epsilon = 1e-12);
        assert_abs_diff_eq!(y, -2.0, epsilon = 1e-12);
        // Heading south: 10 m south is ahead, 2 m east is to the left.
        let (x, y) = enu_to_ego(2.0, -10.0, (-90f64).to_radians());
        assert_abs_diff_eq!(x, 10.0, epsilon = 1e-12);
        assert_abs_diff_eq!(y, 2.0, epsilon = 1e-12);
        // And back.
        let (e, n) = ego_to_enu(10.0, 2.0, (-90f64).to_radians());
        assert_abs_diff_eq!(e, 2.0, epsilon = 1e-12);
        assert_abs_diff_eq!(n, -10.0, epsilon = 1e-12);
    }
}
