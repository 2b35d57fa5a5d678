//! Camera model: pinhole intrinsics with plumb_bob, rational_polynomial or equidistant
//! distortion, built from a `sensor_msgs/CameraInfo` or a rig file, at any image size.

use genmapping_msgs::sensor_msgs::CameraInfo;
use nalgebra::Vector3;

use super::GeometryError;

/// Largest whole divisor of the `camera_info` size an image may arrive at (JPEG's DCT scaling
/// goes to 8; 16 leaves room for drivers that decimate further).
pub const MAX_SIZE_DIVISOR: u32 = 16;

/// Lens distortion of a raw (unrectified) image, as `sensor_msgs/CameraInfo` names it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Distortion {
    /// No distortion (an empty or all-zero `d`).
    None,
    /// OpenCV's radial-tangential model: `[k1, k2, p1, p2, k3]`.
    PlumbBob {
        /// Radial coefficients k1, k2, k3.
        k: [f64; 3],
        /// Tangential coefficients p1, p2.
        p: [f64; 2],
    },
    /// OpenCV's rational model: `[k1, k2, p1, p2, k3, k4, k5, k6]`.
    RationalPolynomial {
        /// Radial coefficients k1 … k6 (k4 … k6 in the denominator).
        k: [f64; 6],
        /// Tangential coefficients p1, p2.
        p: [f64; 2],
    },
    /// OpenCV's fisheye model: `[k1, k2, k3, k4]` on the angle from the optical axis.
    Equidistant {
        /// Coefficients k1 … k4.
        k: [f64; 4],
    },
}

impl Distortion {
    /// The distortion named `model` with coefficients `d`, as a CameraInfo carries them.
    pub fn from_ros(camera: &str, model: &str, d: &[f64]) -> Result<Self, GeometryError> {
        let bad = |reason: String| GeometryError::Distortion {
            camera: camera.to_string(),
            reason,
        };
        if let Some(i) = d.iter().position(|v| !v.is_finite()) {
            return Err(bad(format!("coefficient d[{i}] = {} is not finite", d[i])));
        }
        let get = |i: usize| d.get(i).copied().unwrap_or(0.0);
        // An empty D (or all zeros) means an undistorted image whatever the model says; drivers
        // publishing rectified images do that.
        let all_zero = d.iter().all(|&v| v == 0.0);
        let dist = match model {
            "plumb_bob" => {
                if !(d.is_empty() || d.len() == 4 || d.len() == 5) {
                    return Err(bad(format!(
                        "plumb_bob takes 5 coefficients, got {}",
                        d.len()
                    )));
                }
                Distortion::PlumbBob {
                    k: [get(0), get(1), get(4)],
                    p: [get(2), get(3)],
                }
            }
            "rational_polynomial" => {
                if !(d.is_empty() || (4..=8).contains(&d.len())) {
                    return Err(bad(format!(
                        "rational_polynomial takes 8 coefficients, got {}",
                        d.len()
                    )));
                }
                Distortion::RationalPolynomial {
                    k: [get(0), get(1), get(4), get(5), get(6), get(7)],
                    p: [get(2), get(3)],
                }
            }
            "equidistant" | "fisheye" => {
                if !(d.is_empty() || d.len() == 4) {
                    return Err(bad(format!(
                        "equidistant takes 4 coefficients, got {}",
                        d.len()
                    )));
                }
                Distortion::Equidistant {
                    k: [get(0), get(1), get(2), get(3)],
                }
            }
            "" if all_zero => Distortion::None,
            other => return Err(bad(format!("unknown distortion model {other:?}"))),
        };
        Ok(if all_zero { Distortion::None } else { dist })
    }

    /// The ROS name and coefficient vector of this distortion.
    pub fn to_ros(&self) -> (&'static str, Vec<f64>) {
        match *self {
            Distortion::None => ("plumb_bob", vec![0.0; 5]),
            Distortion::PlumbBob { k, p } => ("plumb_bob", vec![k[0], k[1], p[0], p[1], k[2]]),
            Distortion::RationalPolynomial { k, p } => (
                "rational_polynomial",
                vec![k[0], k[1], p[0], p[1], k[2], k[3], k[4], k[5]],
            ),
            Distortion::Equidistant { k } => ("equidistant", k.to_vec()),
        }
    }

    /// Distorts normalized image coordinates (x/z, y/z) of a point in front of the camera.
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        match *self {
            Distortion::None => (x, y),
            Distortion::PlumbBob { k, p } => {
                let r2 = x * x + y * y;
                let radial = 1.0 + r2 * (k[0] + r2 * (k[1] + r2 * k[2]));
                tangential(x, y, r2, radial, p)
            }
            Distortion::RationalPolynomial { k, p } => {
                let r2 = x * x + y * y;
                let num = 1.0 + r2 * (k[0] + r2 * (k[1] + r2 * k[2]));
                let den = 1.0 + r2 * (k[3] + r2 * (k[4] + r2 * k[5]));
                tangential(x, y, r2, num / den, p)
            }
            Distortion::Equidistant { k } => {
                let r = (x * x + y * y).sqrt();
                if r < 1e-12 {
                    return (x, y);
                }
                let theta = r.atan();
                let t2 = theta * theta;
                let theta_d = theta * (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))));
                let s = theta_d / r;
                (x * s, y * s)
            }
        }
    }

    /// Radial distortion factor along the radius only, for the monotonicity search.
    fn radial_image_of(&self, r: f64) -> f64 {
        self.distort(r, 0.0).0
    }

    /// Largest undistorted radius (tan of the angle off-axis) up to which the mapping is
    /// monotonic, so that every point inside maps to a unique image point.
    ///
    /// Polynomial models fold back beyond some radius (the Argoverse 2 lenses at r ≈ 1.5): a far
    /// ground point would land back inside the image as a ghost. Points beyond this radius are
    /// treated as not visible.
    pub fn max_valid_radius(&self) -> f64 {
        const LIMIT: f64 = 20.0; // ~87° off-axis; beyond that no lens here sees the ground usefully.
        if matches!(self, Distortion::None) {
            return f64::INFINITY;
        }
        let steps = 4000;
        let mut prev = 0.0;
        for i in 1..=steps {
            let r = LIMIT * i as f64 / steps as f64;
            let rd = self.radial_image_of(r);
            if rd <= prev {
                return LIMIT * (i - 1) as f64 / steps as f64;
            }
            prev = rd;
        }
        LIMIT
    }

    /// Undistorts distorted normalized coordinates back to (x/z, y/z) by Newton iterations.
    ///
    /// Returns `None` where the iteration does not converge (outside the model's valid range).
    pub fn undistort(&self, xd: f64, yd: f64) -> Option<(f64, f64)> {
        if matches!(self, Distortion::None) {
            return Some((xd, yd));
        }
        let (mut x, mut y) = (xd, yd);
        for _ in 0..50 {
            let (fx, fy) = self.distort(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            if ex.abs() < 1e-12 && ey.abs() < 1e-12 {
                return Some((x, y));
            }
            // Numerical Jacobian: the models are smooth and this runs off the hot path.
            let h = 1e-7 * (1.0 + x.abs().max(y.abs()));
            let (ax, ay) = self.distort(x + h, y);
            let (bx, by) = self.distort(x, y + h);
            let (j11, j21) = ((ax - fx) / h, (ay - fy) / h);
            let (j12, j22) = ((bx - fx) / h, (by - fy) / h);
            let det = j11 * j22 - j12 * j21;
            if !det.is_finite() || det.abs() < 1e-15 {
                return None;
            }
            x -= (j22 * ex - j12 * ey) / det;
            y -= (-j21 * ex + j11 * ey) / det;
            if !(x.is_finite() && y.is_finite()) {
                return None;
            }
        }
        let (fx, fy) = self.distort(x, y);
        ((fx - xd).abs() < 1e-9 && (fy - yd).abs() < 1e-9).then_some((x, y))
    }
}

fn tangential(x: f64, y: f64, r2: f64, radial: f64, p: [f64; 2]) -> (f64, f64) {
    let xy = x * y;
    (
        x * radial + 2.0 * p[0] * xy + p[1] * (r2 + 2.0 * x * x),
        y * radial + p[0] * (r2 + 2.0 * y * y) + 2.0 * p[1] * xy,
    )
}

/// A camera's intrinsics at the size its images arrive in: what projects optical-frame points to
/// pixels (ROS/OpenCV convention: (0, 0) is the centre of the top-left pixel).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraModel {
    /// Camera name (a rig name like `CAM_FRONT`, or the topic's camera name).
    pub name: String,
    /// Optical frame (z forward, x right, y down), as in `camera_info.header.frame_id`.
    pub frame_id: String,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along u, pixels.
    pub fx: f64,
    /// Focal length along v, pixels.
    pub fy: f64,
    /// Principal point u, pixels.
    pub cx: f64,
    /// Principal point v, pixels.
    pub cy: f64,
    /// Skew term K[0][1], pixels (0 for all real rigs here).
    pub skew: f64,
    /// Lens distortion of the raw image.
    pub distortion: Distortion,
    /// Cached [`Distortion::max_valid_radius`], squared.
    max_r2: f64,
}

impl CameraModel {
    /// A camera from a row-major K, a distortion and the image size; validates everything.
    pub fn new(
        name: &str,
        frame_id: &str,
        width: u32,
        height: u32,
        k: &[f64; 9],
        distortion: Distortion,
    ) -> Result<Self, GeometryError> {
        let bad = |reason: String| GeometryError::Intrinsics {
            camera: name.to_string(),
            reason,
        };
        if width == 0 || height == 0 {
            return Err(bad(format!("image size {width}×{height} is empty")));
        }
        if let Some(i) = k.iter().position(|v| !v.is_finite()) {
            return Err(bad(format!("K[{i}] = {} is not finite", k[i])));
        }
        if k[6] != 0.0 || k[7] != 0.0 || k[8] == 0.0 {
            return Err(bad(format!(
                "K's last row is [{}, {}, {}], expected [0, 0, 1]",
                k[6], k[7], k[8]
            )));
        }
        let s = 1.0 / k[8];
        let (fx, skew, cx, fy, cy) = (k[0] * s, k[1] * s, k[2] * s, k[4] * s, k[5] * s);
        if k[3] != 0.0 {
            return Err(bad(format!("K[1][0] = {} must be 0", k[3])));
        }
        if fx.abs() < 1e-9 || fy.abs() < 1e-9 {
            return Err(bad(format!("K is singular (fx = {fx}, fy = {fy})")));
        }
        if fx < 0.0 || fy < 0.0 {
            return Err(bad(format!(
                "focal lengths must be positive (fx = {fx}, fy = {fy})"
            )));
        }
        let r = distortion.max_valid_radius();
        Ok(Self {
            name: name.to_string(),
            frame_id: frame_id.to_string(),
            width,
            height,
            fx,
            fy,
            cx,
            cy,
            skew,
            distortion,
            max_r2: r * r,
        })
    }

    /// The camera a `CameraInfo` describes, for images of `image_size` (None: the size the
    /// CameraInfo implies after its binning and ROI).
    ///
    /// Binning 0 means 1 and an all-zero ROI means the full image, as CameraInfo defines them.
    /// K is used (raw images); P only stands in when K is all zero, as some drivers publish.
    pub fn from_camera_info(
        name: &str,
        info: &CameraInfo,
        image_size: Option<(u32, u32)>,
    ) -> Result<Self, GeometryError> {
        let distortion = Distortion::from_ros(name, &info.distortion_model, &info.d)?;
        let mut k = info.k;
        if k.iter().all(|&v| v == 0.0) {
            let p = &info.p;
            k = [p[0], p[1], p[2], p[4], p[5], p[6], p[8], p[9], p[10]];
        }
        let full = Self::new(
            name,
            &info.header.frame_id,
            info.width,
            info.height,
            &k,
            distortion,
        )?;
        let bx = info.binning_x.max(1);
        let by = info.binning_y.max(1);
        let roi = &info.roi;
        let full_roi = roi.x_offset == 0 && roi.y_offset == 0 && roi.width == 0 && roi.height == 0;
        let cropped = if full_roi {
            full
        } else {
            if roi.width == 0
                || roi.height == 0
                || roi.x_offset.saturating_add(roi.width) > info.width
                || roi.y_offset.saturating_add(roi.height) > info.height
            {
                return Err(GeometryError::Intrinsics {
                    camera: name.to_string(),
                    reason: format!(
                        "ROI {}×{} at ({}, {}) does not fit the {}×{} image",
                        roi.width, roi.height, roi.x_offset, roi.y_offset, info.width, info.height
                    ),
                });
            }
            full.cropped(roi.x_offset, roi.y_offset, roi.width, roi.height)
        };
        let binned = if bx == 1 && by == 1 {
            cropped
        } else {
            let (w, h) = (cropped.width / bx, cropped.height / by);
            if w == 0 || h == 0 {
                return Err(GeometryError::Intrinsics {
                    camera: name.to_string(),
                    reason: format!("binning {bx}×{by} leaves an empty image"),
                });
            }
            cropped.scaled(1.0 / bx as f64, 1.0 / by as f64, w, h)
        };
        match image_size {
            Some((w, h)) if (w, h) != (binned.width, binned.height) => {
                let (bw, bh) = (binned.width, binned.height);
                // Decoders scale by whole divisors (JPEG's DCT scaling by 2, 4 or 8, image
                // pipelines by any), rounding either way; any other size is a camera_info that
                // does not describe these images, and intrinsics scaled to it would be wrong.
                let fits = |got: u32, full: u32, k: u32| got == full / k || got == full.div_ceil(k);
                if !(2..=MAX_SIZE_DIVISOR).any(|k| fits(w, bw, k) && fits(h, bh, k)) {
                    return Err(GeometryError::Intrinsics {
                        camera: name.to_string(),
                        reason: format!(
                            "the image is {w}×{h} but camera_info describes {bw}×{bh} (after ROI \
                             and binning): neither that size nor a whole fraction of it"
                        ),
                    });
                }
                binned.resized(w, h)
            }
            _ => Ok(binned),
        }
    }

    /// A CameraInfo describing this camera (full image, no binning, identity R, P = [K | 0]).
    pub fn to_camera_info(&self) -> CameraInfo {
        let (model, d) = self.distortion.to_ros();
        let mut info = CameraInfo {
            width: self.width,
            height: self.height,
            distortion_model: model.to_string(),
            d,
            k: self.k(),
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            ..Default::default()
        };
        info.header.frame_id = self.frame_id.clone();
        info.p = [
            self.fx, self.skew, self.cx, 0.0, 0.0, self.fy, self.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ];
        info
    }

    /// The row-major camera matrix K.
    pub fn k(&self) -> [f64; 9] {
        [
            self.fx, self.skew, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0,
        ]
    }

    /// This camera for images resized to `width`×`height` (the scaling convention of
    /// docs/DESIGN.md, Frames u′ = (u + 0.5)·s − 0.5, applied to the principal point; focal lengths
    /// scale by s).
    pub fn resized(&self, width: u32, height: u32) -> Result<Self, GeometryError> {
        if width == 0 || height == 0 {
            return Err(GeometryError::Intrinsics {
                camera: self.name.clone(),
                reason: format!("image size {width}×{height} is empty"),
            });
        }
        let sx = width as f64 / self.width as f64;
        let sy = height as f64 / self.height as f64;
        Ok(self.scaled(sx, sy, width, height))
    }

    fn scaled(&self, sx: f64, sy: f64, width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            fx: self.fx * sx,
            fy: self.fy * sy,
            skew: self.skew * sx,
            cx: (self.cx + 0.5) * sx - 0.5,
            cy: (self.cy + 0.5) * sy - 0.5,
            ..self.clone()
        }
    }

    fn cropped(&self, x0: u32, y0: u32, width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            cx: self.cx - x0 as f64,
            cy: self.cy - y0 as f64,
            ..self.clone()
        }
    }

    /// Pixel (u, v) of a point in the optical frame, or `None` if it is behind the camera or
    /// beyond the lens model's valid field of view. The pixel may lie outside the image.
    #[inline]
    pub fn project(&self, p: &Vector3<f64>) -> Option<(f64, f64)> {
        if p.z <= 1e-6 {
            return None;
        }
        let (x, y) = (p.x / p.z, p.y / p.z);
        if x * x + y * y > self.max_r2 {
            return None;
        }
        let (xd, yd) = self.distortion.distort(x, y);
        Some((
            self.fx * xd + self.skew * yd + self.cx,
            self.fy * yd + self.cy,
        ))
    }

    /// Whether pixel (u, v) lies on the image (pixel centres at integers, edges at ±0.5).
    #[inline]
    pub fn in_image(&self, u: f64, v: f64) -> bool {
        u >= -0.5 && v >= -0.5 && u < self.width as f64 - 0.5 && v < self.height as f64 - 0.5
    }

    /// The ray through pixel (u, v) as a unit vector in the optical frame (z > 0), or `None` if
    /// the pixel is outside the lens model's valid range.
    pub fn unproject(&self, u: f64, v: f64) -> Option<Vector3<f64>> {
        let yd = (v - self.cy) / self.fy;
        let xd = (u - self.cx - self.skew * yd) / self.fx;
        let (x, y) = self.distortion.undistort(xd, yd)?;
        if x * x + y * y > self.max_r2 {
            return None;
        }
        Some(Vector3::new(x, y, 1.0).normalize())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use genmapping_msgs::sensor_msgs::RegionOfInterest;

    fn pinhole() -> CameraModel {
        let k = [1000.0, 0.0, 800.0, 0.0, 1000.0, 450.0, 0.0, 0.0, 1.0];
        CameraModel::new("cam", "cam_optical", 1600, 900, &k, Distortion::None).unwrap()
    }

    #[test]
    fn pinhole_projects_by_hand() {
        // (1, −0.5, 10) m in the optical frame: u = 1000·0.1 + 800, v = 1000·(−0.05) + 450.
        let (u, v) = pinhole().project(&Vector3::new(1.0, -0.5, 10.0)).unwrap();
        assert_relative_eq!(u, 900.0, epsilon = 1e-9);
        assert_relative_eq!(v, 400.0, epsilon = 1e-9);
        assert!(pinhole().project(&Vector3::new(0.0, 0.0, -1.0)).is_none());
    }

    #[test]
    fn plumb_bob_projects_by_hand() {
        let d = Distortion::from_ros("c", "plumb_bob", &[-0.2, 0.05, 0.001, -0.002, 0.01]).unwrap();
        let k = [1000.0, 0.0, 800.0, 0.0, 1000.0, 450.0, 0.0, 0.0, 1.0];
        let cam = CameraModel::new("c", "f", 1600, 900, &k, d).unwrap();
        // x = 0.3, y = 0.2 → r² = 0.13; radial = 1 − 0.2·0.13 + 0.05·0.0169 + 0.01·0.002197
        let (x, y, r2) = (0.3_f64, 0.2_f64, 0.13_f64);
        let radial = 1.0 - 0.2 * r2 + 0.05 * r2 * r2 + 0.01 * r2 * r2 * r2;
        let xd = x * radial + 2.0 * 0.001 * x * y + (-0.002) * (r2 + 2.0 * x * x);
        let yd = y * radial + 0.001 * (r2 + 2.0 * y * y) + 2.0 * (-0.002) * x * y;
        let (u, v) = cam.project(&Vector3::new(3.0, 2.0, 10.0)).unwrap();
        assert_relative_eq!(u, 1000.0 * xd + 800.0, epsilon = 1e-9);
        assert_relative_eq!(v, 1000.0 * yd + 450.0, epsilon = 1e-9);
        // Hand-evaluated numbers, so the formula above is not just restated: xd ≈ 0.29196.
        assert_relative_eq!(xd, 0.291_960_1, epsilon = 1e-6);
    }

    #[test]
    fn equidistant_projects_by_hand() {
        let d = Distortion::from_ros("c", "equidistant", &[0.1, 0.0, 0.0, 0.0]).unwrap();
        let k = [500.0, 0.0, 640.0, 0.0, 500.0, 480.0, 0.0, 0.0, 1.0];
        let cam = CameraModel::new("c", "f", 1280, 960, &k, d).unwrap();
        // Point 45° off-axis along x: θ = π/4, θ_d = θ(1 + 0.1θ²), r = 1.
        let theta = std::f64::consts::FRAC_PI_4;
        let theta_d = theta * (1.0 + 0.1 * theta * theta);
        let (u, v) = cam.project(&Vector3::new(1.0, 0.0, 1.0)).unwrap();
        assert_relative_eq!(u, 640.0 + 500.0 * theta_d, epsilon = 1e-9);
        assert_relative_eq!(v, 480.0, epsilon = 1e-9);
    }

    #[test]
    fn project_unproject_round_trip() {
        let models = [
            Distortion::None,
            Distortion::from_ros("c", "plumb_bob", &[-0.28, -0.037, 0.0005, -0.0003, 0.105])
                .unwrap(),
            Distortion::from_ros(
                "c",
                "rational_polynomial",
                &[0.1, -0.02, 0.0, 0.0, 0.001, 0.05, 0.0, 0.0],
            )
            .unwrap(),
            Distortion::from_ros("c", "equidistant", &[0.05, -0.01, 0.002, 0.0]).unwrap(),
        ];
        let k = [1200.0, 0.0, 1024.0, 0.0, 1200.0, 775.0, 0.0, 0.0, 1.0];
        for d in models {
            let cam = CameraModel::new("c", "f", 2048, 1550, &k, d).unwrap();
            for &(u, v) in &[
                (0.0, 0.0),
                (1024.0, 775.0),
                (2047.0, 1549.0),
                (300.5, 1200.25),
            ] {
                let ray = cam.unproject(u, v).unwrap();
                let (u2, v2) = cam.project(&(ray * 7.0)).unwrap();
                assert!(
                    (u2 - u).abs() < 1e-6 && (v2 - v).abs() < 1e-6,
                    "{d:?}: {u},{v} → {u2},{v2}"
                );
            }
        }
    }

    #[test]
    fn folding_distortion_rejects_far_off_axis_points() {
        // r_d = r − 0.3 r³ peaks at r = 1/√0.9 ≈ 1.054 and folds back after it.
        let d = Distortion::from_ros("c", "plumb_bob", &[-0.3, 0.0, 0.0, 0.0, 0.0]).unwrap();
        let r = d.max_valid_radius();
        assert!((r - 1.0 / 0.9_f64.sqrt()).abs() < 0.01, "max radius {r}");
        let k = [1000.0, 0.0, 800.0, 0.0, 1000.0, 450.0, 0.0, 0.0, 1.0];
        let cam = CameraModel::new("c", "f", 1600, 900, &k, d).unwrap();
        // At r = 1.6 the polynomial gives r_d = 0.37, which would be a ghost inside the image.
        assert!(cam.project(&Vector3::new(1.6, 0.0, 1.0)).is_none());
        assert!(cam.project(&Vector3::new(0.5, 0.0, 1.0)).is_some());
        // The Argoverse 2 lenses are monotonic over any useful field of view.
        let av = Distortion::from_ros("c", "plumb_bob", &[-0.2818, -0.0373, 0.0, 0.0, 0.1046]);
        assert!(av.unwrap().max_valid_radius() > 10.0);
    }

    #[test]
    fn camera_info_binning_roi_and_resizing() {
        let mut info = pinhole().to_camera_info();
        info.header.frame_id = "cam_optical".into();
        let same = CameraModel::from_camera_info("cam", &info, None).unwrap();
        assert_eq!(same, pinhole());
        // Binning 0 means 1.
        info.binning_x = 0;
        info.binning_y = 0;
        assert_eq!(
            CameraModel::from_camera_info("cam", &info, None).unwrap(),
            pinhole()
        );
        // Binning 2: 800×450, pixel centres follow u′ = (u + 0.5)/2 − 0.5.
        info.binning_x = 2;
        info.binning_y = 2;
        let b = CameraModel::from_camera_info("cam", &info, None).unwrap();
        assert_eq!((b.width, b.height), (800, 450));
        assert_relative_eq!(b.fx, 500.0);
        assert_relative_eq!(b.cx, 399.75);
        // A point seen at full-res pixel u lands at (u + 0.5)/2 − 0.5 in the binned image.
        let p = Vector3::new(1.0, -0.5, 10.0);
        let (u, v) = pinhole().project(&p).unwrap();
        let (ub, vb) = b.project(&p).unwrap();
        assert_relative_eq!(ub, (u + 0.5) / 2.0 - 0.5, epsilon = 1e-9);
        assert_relative_eq!(vb, (v + 0.5) / 2.0 - 0.5, epsilon = 1e-9);
        // ROI: a 400×300 window at (100, 50) of the full image shifts the principal point.
        info.binning_x = 1;
        info.binning_y = 1;
        info.roi = RegionOfInterest {
            x_offset: 100,
            y_offset: 50,
            width: 400,
            height: 300,
            do_rectify: false,
        };
        let r = CameraModel::from_camera_info("cam", &info, None).unwrap();
        assert_eq!((r.width, r.height), (400, 300));
        let (ur, vr) = r.project(&p).unwrap();
        assert_relative_eq!(ur, u - 100.0, epsilon = 1e-9);
        assert_relative_eq!(vr, v - 50.0, epsilon = 1e-9);
        // An image arriving at half size scales the intrinsics the same way.
        info.roi = RegionOfInterest::default();
        let s = CameraModel::from_camera_info("cam", &info, Some((800, 450))).unwrap();
        assert_eq!(s, b);
        // A JPEG decoded at 1/8 rounds up (1600×900 → 200×113); both roundings are accepted.
        for size in [(200, 113), (200, 112), (400, 225)] {
            CameraModel::from_camera_info("cam", &info, Some(size)).unwrap();
        }
        // A size that is no whole fraction of the calibration's is refused, naming both.
        for size in [(640, 480), (800, 451), (1601, 900), (3200, 1800)] {
            let e = CameraModel::from_camera_info("cam", &info, Some(size)).unwrap_err();
            let text = e.to_string();
            assert!(
                text.contains(&format!("{}×{}", size.0, size.1)) && text.contains("1600×900"),
                "{text}"
            );
        }
    }

    #[test]
    fn bad_calibration_is_a_typed_error_naming_the_camera() {
        let mut info = pinhole().to_camera_info();
        info.k[0] = f64::NAN;
        let e = CameraModel::from_camera_info("CAM_FRONT", &info, None).unwrap_err();
        assert!(
            e.to_string().contains("CAM_FRONT") && e.to_string().contains("not finite"),
            "{e}"
        );
        let mut info = pinhole().to_camera_info();
        info.k = [0.0; 9];
        info.p = [0.0; 12];
        let e = CameraModel::from_camera_info("CAM_FRONT", &info, None).unwrap_err();
        assert!(e.to_string().contains("CAM_FRONT"), "{e}");
        let mut info = pinhole().to_camera_info();
        info.k[0] = 0.0;
        let e = CameraModel::from_camera_info("CAM_BACK", &info, None).unwrap_err();
        assert!(e.to_string().contains("singular"), "{e}");
        let mut info = pinhole().to_camera_info();
        info.distortion_model = "kannala_brandt_9".into();
        info.d = vec![0.1; 9];
        let e = CameraModel::from_camera_info("CAM_BACK", &info, None).unwrap_err();
        assert!(
            e.to_string().contains("CAM_BACK") && e.to_string().contains("unknown"),
            "{e}"
        );
        let mut info = pinhole().to_camera_info();
        info.width = 0;
        let e = CameraModel::from_camera_info("CAM_BACK", &info, None).unwrap_err();
        assert!(e.to_string().contains("empty"), "{e}");
        let mut info = pinhole().to_camera_info();
        info.roi = RegionOfInterest {
            x_offset: 1500,
            y_offset: 0,
            width: 400,
            height: 100,
            do_rectify: false,
        };
        assert!(CameraModel::from_camera_info("CAM_BACK", &info, None).is_err());
    }

    #[test]
    fn p_stands_in_for_an_all_zero_k() {
        let mut info = pinhole().to_camera_info();
        info.k = [0.0; 9];
        assert_eq!(
            CameraModel::from_camera_info("cam", &info, None)
                .unwrap()
                .fx,
            1000.0
        );
    }
}
