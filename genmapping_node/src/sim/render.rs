//! Ray casting a world through a camera rig: every pixel's ray (lens distortion included via
//! `CameraModel::unproject`) against the ground, the curbs and raised sidewalks, and boxes.

use nalgebra::Vector3;
use rayon::prelude::*;

use super::appearance::Appearance;
use super::world::{BoxKind, SimBox, Surface, World};
use crate::geometry::Rig;
use crate::grid::BevGrid;

/// The rays of one camera in `base_link`, cached because the rig does not change per frame.
#[derive(Debug, Clone)]
struct CameraRays {
    width: usize,
    height: usize,
    /// Unit ray per pixel (row-major) in `base_link`; x is NaN outside the lens model.
    dirs: Vec<[f32; 3]>,
    origin: Vector3<f64>,
}

/// A rendered camera image with its depth (metres along the ray; infinite for sky).
#[derive(Debug, Clone)]
pub struct CameraRender {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// RGB8, row-major.
    pub rgb: Vec<u8>,
    /// Depth per pixel, metres (`f32::INFINITY` where the ray hits nothing).
    pub depth: Vec<f32>,
}

/// Exposure and white balance of one camera in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exposure {
    /// Overall gain (1 = nominal).
    pub gain: f32,
    /// Per-channel white-balance gains.
    pub white_balance: [f32; 3],
}

impl Default for Exposure {
    /// Nominal exposure, neutral white balance.
    fn default() -> Self {
        Self {
            gain: 1.0,
            white_balance: [1.0; 3],
        }
    }
}

/// The conditions of one frame: light, the drive's look, and how the car's body sits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conditions {
    /// Unit vector towards the sun (world frame, z up).
    pub sun: [f64; 3],
    /// Seed of the sensor noise pattern.
    pub noise_seed: u64,
    /// Shadows, wear and sky of the drive ([`Appearance::PLAIN`]: none).
    pub appearance: Appearance,
    /// Body roll, pitch (radians) and heave (metres) the calibration does not know about.
    pub body: (f64, f64, f64),
}

impl Conditions {
    /// Clear light from `sun`, the plain look, the body where the calibration says.
    pub fn plain(sun: [f64; 3], noise_seed: u64) -> Self {
        Self {
            sun,
            noise_seed,
            appearance: Appearance::PLAIN,
            body: (0.0, 0.0, 0.0),
        }
    }
}

/// A box placed at one frame's time, with what the ray test needs precomputed.
#[derive(Debug, Clone, Copy)]
pub struct PlacedBox {
    center: [f64; 3],
    half: [f64; 3],
    cos: f64,
    sin: f64,
    color: [f32; 3],
    kind: BoxKind,
}

impl PlacedBox {
    /// Places `b` at time `t`.
    pub fn at(b: &SimBox, t: f64) -> Self {
        let (c, yaw) = b.pose_at(t);
        Self {
            center: [c.x, c.y, b.z0 + b.size[2] / 2.0],
            half: [b.size[0] / 2.0, b.size[1] / 2.0, b.size[2] / 2.0],
            cos: yaw.cos(),
            sin: yaw.sin(),
            color: b.color,
            kind: b.kind,
        }
    }

    fn corners(&self) -> [Vector3<f64>; 8] {
        let mut out = [Vector3::zeros(); 8];
        for (i, o) in out.iter_mut().enumerate() {
            let lx = if i & 1 == 0 {
                -self.half[0]
            } else {
                self.half[0]
            };
            let ly = if i & 2 == 0 {
                -self.half[1]
            } else {
                self.half[1]
            };
            let lz = if i & 4 == 0 {
                -self.half[2]
            } else {
                self.half[2]
            };
            *o = Vector3::new(
                self.center[0] + self.cos * lx - self.sin * ly,
                self.center[1] + self.sin * lx + self.cos * ly,
                self.center[2] + lz,
            );
        }
        out
    }

    /// Entry distance along the ray and the local face normal axis (0, 1, 2 with sign), if hit.
    #[inline]
    fn hit(&self, o: &[f64; 3], d: &[f64; 3]) -> Option<(f64, usize, f64, f64)> {
        let dx = o[0] - self.center[0];
        let dy = o[1] - self.center[1];
        let lo = [
            self.cos * dx + self.sin * dy,
            -self.sin * dx + self.cos * dy,
            o[2] - self.center[2],
        ];
        let ld = [
            self.cos * d[0] + self.sin * d[1],
            -self.sin * d[0] + self.cos * d[1],
            d[2],
        ];
        let mut t0 = f64::NEG_INFINITY;
        let mut t1 = f64::INFINITY;
        let mut axis = 0;
        for k in 0..3 {
            if ld[k].abs() < 1e-12 {
                if lo[k].abs() > self.half[k] {
                    return None;
                }
                continue;
            }
            let inv = 1.0 / ld[k];
            let (mut a, mut b) = ((-self.half[k] - lo[k]) * inv, (self.half[k] - lo[k]) * inv);
            if a > b {
                std::mem::swap(&mut a, &mut b);
            }
            if a > t0 {
                t0 = a;
                axis = k;
            }
            t1 = t1.min(b);
            if t0 > t1 {
                return None;
            }
        }
        if t0 <= 1e-6 {
            return None;
        }
        // Height of the hit relative to the box centre, for window bands.
        let z_rel = (lo[2] + ld[2] * t0) / self.half[2];
        Some((t0, axis, -ld[axis].signum(), z_rel))
    }

    /// World-frame normal of a face.
    fn normal(&self, axis: usize, sign: f64) -> [f64; 3] {
        match axis {
            0 => [self.cos * sign, self.sin * sign, 0.0],
            1 => [-self.sin * sign, self.cos * sign, 0.0],
            _ => [0.0, 0.0, sign],
        }
    }
}

/// Renders worlds through one rig; holds the per-pixel rays of every camera.
#[derive(Debug, Clone)]
pub struct Renderer {
    rig: Rig,
    cams: Vec<CameraRays>,
    /// Display encoding (gamma 1/2.2) of linear values in steps of 1/4096: `powf` per channel
    /// and pixel was a fifth of the frame time.
    gamma: Vec<u8>,
}

/// Steps of the gamma table.
const GAMMA_STEPS: usize = 4096;

/// Integer hash → [0, 1).
#[inline]
pub(super) fn hash01(a: i64, b: i64, seed: u64) -> f32 {
    let mut h = (a as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (b as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ seed.wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 29;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 32;
    (h >> 40) as f32 / (1u64 << 24) as f32
}

/// Smooth value noise in [0, 1) at unit cell scale.
#[inline]
pub(super) fn value_noise(x: f64, y: f64, seed: u64) -> f32 {
    let (fx, fy) = (x.floor(), y.floor());
    let (tx, ty) = ((x - fx) as f32, (y - fy) as f32);
    let (ix, iy) = (fx as i64, fy as i64);
    let a = hash01(ix, iy, seed);
    let b = hash01(ix + 1, iy, seed);
    let c = hash01(ix, iy + 1, seed);
    let d = hash01(ix + 1, iy + 1, seed);
    let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
    let top = a + (b - a) * sx;
    let bot = c + (d - c) * sx;
    top + (bot - top) * sy
}

impl Renderer {
    /// Precomputes the rays of every camera of `rig` (at the rig's image sizes).
    pub fn new(rig: &Rig) -> Self {
        let cams = rig
            .cameras
            .iter()
            .map(|c| {
                let m = &c.model;
                let (w, h) = (m.width as usize, m.height as usize);
                let rot = c.base_link_from_camera.rotation;
                let mut dirs = vec![[f32::NAN; 3]; w * h];
                dirs.par_chunks_mut(w).enumerate().for_each(|(v, row)| {
                    for (u, o) in row.iter_mut().enumerate() {
                        if let Some(r) = m.unproject(u as f64, v as f64) {
                            let d = rot * r;
                            *o = [d.x as f32, d.y as f32, d.z as f32];
                        }
                    }
                });
                CameraRays {
                    width: w,
                    height: h,
                    dirs,
                    origin: c.base_link_from_camera.translation.vector,
                }
            })
            .collect();
        let gamma = (0..=GAMMA_STEPS)
            .map(|i| ((i as f32 / GAMMA_STEPS as f32).powf(1.0 / 2.2) * 255.0 + 0.5) as u8)
            .collect();
        Self {
            rig: rig.clone(),
            cams,
            gamma,
        }
    }

    /// The rig rendered through.
    pub fn rig(&self) -> &Rig {
        &self.rig
    }

    /// Renders camera `cam` at ego pose (x, y, yaw) in the world with `boxes` placed.
    pub fn render_camera(
        &self,
        world: &World,
        boxes: &[PlacedBox],
        pose: (f64, f64, f64),
        cam: usize,
        conditions: &Conditions,
        exposure: Exposure,
    ) -> CameraRender {
        let rays = &self.cams[cam];
        let (w, h) = (rays.width, rays.height);
        let (ex, ey, yaw) = pose;
        let (cy, sy) = (yaw.cos(), yaw.sin());
        // The body's roll and pitch turn the camera's rays and position about base_link.
        let (roll, pitch, heave) = conditions.body;
        let tilt = nalgebra::Rotation3::from_euler_angles(roll, pitch, 0.0);
        let tilted = roll != 0.0 || pitch != 0.0;
        let ob = tilt * rays.origin + Vector3::new(0.0, 0.0, heave);
        let o = [ex + cy * ob.x - sy * ob.y, ey + sy * ob.x + cy * ob.y, ob.z];
        let cull = self.cull(boxes, pose, cam);
        let sun = conditions.sun;
        let ambient = conditions.appearance.ambient;
        let scene = Scene {
            world,
            boxes,
            look: &conditions.appearance,
            o,
            sun,
            sun_az: sun[1].atan2(sun[0]),
            ambient,
            direct: (1.0 - ambient) * sun[2].max(0.0) as f32,
        };
        let gamma = &self.gamma;
        let mut rgb = vec![0u8; w * h * 3];
        let mut depth = vec![f32::INFINITY; w * h];
        let gains = [
            exposure.gain * exposure.white_balance[0],
            exposure.gain * exposure.white_balance[1],
            exposure.gain * exposure.white_balance[2],
        ];
        rgb.par_chunks_mut(w * 3)
            .zip(depth.par_chunks_mut(w))
            .enumerate()
            .for_each(|(v, (row, drow))| {
                let row_boxes: Vec<&(usize, [f64; 4])> = cull
                    .iter()
                    .filter(|(_, r)| (v as f64) >= r[2] && (v as f64) <= r[3])
                    .collect();
                for u in 0..w {
                    let db = rays.dirs[v * w + u];
                    if db[0].is_nan() {
                        continue;
                    }
                    let (bx, by, bz) = if tilted {
                        let r = tilt * Vector3::new(db[0] as f64, db[1] as f64, db[2] as f64);
                        (r.x, r.y, r.z)
                    } else {
                        (db[0] as f64, db[1] as f64, db[2] as f64)
                    };
                    let d = [cy * bx - sy * by, sy * bx + cy * by, bz];
                    let (best_t, color) = scene.trace(&d, u, &row_boxes);
                    let noise = (hash01(u as i64, v as i64, conditions.noise_seed) - 0.5) * 0.02;
                    let px = &mut row[u * 3..u * 3 + 3];
                    for c in 0..3 {
                        let lin = (color[c] * gains[c] + noise).clamp(0.0, 1.0);
                        px[c] = gamma[(lin * GAMMA_STEPS as f32) as usize];
                    }
                    drow[u] = best_t as f32;
                }
            });
        CameraRender {
            width: w,
            height: h,
            rgb,
            depth,
        }
    }

    /// Image rectangles (u0, u1, v0, v1) of the boxes that camera `cam` may see.
    fn cull(
        &self,
        boxes: &[PlacedBox],
        pose: (f64, f64, f64),
        cam: usize,
    ) -> Vec<(usize, [f64; 4])> {
        let rc = &self.rig.cameras[cam];
        let (w, h) = (rc.model.width as f64, rc.model.height as f64);
        let (ex, ey, yaw) = pose;
        let (c, s) = (yaw.cos(), yaw.sin());
        let cam_from_base = rc.base_link_from_camera.inverse();
        let full = [0.0, w, 0.0, h];
        let mut out = Vec::new();
        for (k, b) in boxes.iter().enumerate() {
            let dx = b.center[0] - ex;
            let dy = b.center[1] - ey;
            if dx * dx + dy * dy > 250.0 * 250.0 {
                continue;
            }
            let pc: Vec<Vector3<f64>> = b
                .corners()
                .iter()
                .map(|p| {
                    let (dx, dy) = (p.x - ex, p.y - ey);
                    let base = nalgebra::Point3::new(c * dx + s * dy, -s * dx + c * dy, p.z);
                    (cam_from_base * base).coords
                })
                .collect();
            if pc.iter().all(|p| p.z <= 0.0) {
                continue;
            }
            let proj: Option<Vec<(f64, f64)>> = pc
                .iter()
                .map(|p| {
                    if p.z > 0.05 {
                        rc.model.project(p)
                    } else {
                        None
                    }
                })
                .collect();
            let rect = match proj {
                None => full,
                Some(uv) => {
                    let (mut u0, mut u1, mut v0, mut v1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
                    for (u, v) in uv {
                        u0 = u0.min(u);
                        u1 = u1.max(u);
                        v0 = v0.min(v);
                        v1 = v1.max(v);
                    }
                    // Padding: distorted edges bow outward between the corners.
                    let pad = 0.03 * (u1 - u0).max(v1 - v0) + 2.0;
                    [u0 - pad, u1 + pad, v0 - pad, v1 + pad]
                }
            };
            if rect[1] < 0.0 || rect[0] > w || rect[3] < 0.0 || rect[2] > h {
                continue;
            }
            out.push((k, rect));
        }
        out
    }

    /// The BEV ground truth projected into camera `cam`: for each pixel whose ray meets the
    /// ground plane z = 0 inside `grid`, the class of that cell; 0 elsewhere (occlusion by boxes
    /// and curbs is ignored, as in IPM).
    pub fn perspective_gt(&self, cam: usize, gt: &[u8], grid: &BevGrid) -> Vec<u8> {
        let rays = &self.cams[cam];
        let (w, h) = (rays.width, rays.height);
        let o = rays.origin;
        let mut out = vec![0u8; w * h];
        out.par_chunks_mut(w).enumerate().for_each(|(v, row)| {
            for (u, px) in row.iter_mut().enumerate() {
                let d = rays.dirs[v * w + u];
                if d[0].is_nan() || d[2] >= -1e-6 {
                    continue;
                }
                let t = -o.z / d[2] as f64;
                let x = o.x + d[0] as f64 * t;
                let y = o.y + d[1] as f64 * t;
                let col = ((x - grid.x_min) / grid.resolution).floor();
                let r = ((y - grid.y_min) / grid.resolution).floor();
                if col >= 0.0 && r >= 0.0 && (col as usize) < grid.cols && (r as usize) < grid.rows
                {
                    *px = gt[r as usize * grid.cols + col as usize];
                }
            }
        });
        let _ = h;
        out
    }
}

/// What every ray of one camera image shares: the world, its lighting and the camera position.
struct Scene<'a> {
    world: &'a World,
    boxes: &'a [PlacedBox],
    look: &'a Appearance,
    /// Camera position in the world.
    o: [f64; 3],
    /// Unit vector towards the sun.
    sun: [f64; 3],
    sun_az: f64,
    ambient: f32,
    /// Share of the light that comes straight from the sun.
    direct: f32,
}

impl Scene<'_> {
    /// Distance and linear colour along world-frame ray `d` of pixel column `u`: the nearest
    /// of the boxes of this row, the ground and the sky (infinitely far).
    fn trace(&self, d: &[f64; 3], u: usize, row_boxes: &[&(usize, [f64; 4])]) -> (f64, [f32; 3]) {
        let (mut best_t, mut color) = self.nearest_box(d, u, row_boxes);
        if d[2] < -1e-9
            && let Some((t, c)) = self.ground(d, best_t)
        {
            best_t = t;
            color = c;
        }
        if best_t.is_infinite() {
            let pal = &self.world.palette;
            let up = d[2].clamp(0.0, 1.0) as f32;
            color = [
                pal.sky[0] * (1.0 - 0.5 * up),
                pal.sky[1] * (1.0 - 0.3 * up),
                pal.sky[2] * (1.0 - 0.1 * up),
            ];
        }
        (best_t, color)
    }

    /// Distance and shaded colour of the nearest box that ray `d` hits (infinite: none).
    fn nearest_box(
        &self,
        d: &[f64; 3],
        u: usize,
        row_boxes: &[&(usize, [f64; 4])],
    ) -> (f64, [f32; 3]) {
        let (o, sun, ambient) = (self.o, self.sun, self.ambient);
        let mut best_t = f64::INFINITY;
        let mut color = [0f32; 3];
        for (k, r) in row_boxes {
            if (u as f64) < r[0] || (u as f64) > r[1] {
                continue;
            }
            let b = &self.boxes[*k];
            if let Some((t, axis, sign, z_rel)) = b.hit(&o, d)
                && t < best_t
            {
                best_t = t;
                let n = b.normal(axis, sign);
                let lambert = (n[0] * sun[0] + n[1] * sun[1] + n[2] * sun[2]).max(0.0);
                let mut shade = ambient + (1.0 - ambient) * lambert as f32;
                // Glass bands on vehicle sides, windows on buildings.
                let glass = match b.kind {
                    BoxKind::Vehicle => axis != 2 && z_rel > 0.15,
                    BoxKind::Building => {
                        axis != 2 && {
                            let p = [o[0] + d[0] * t, o[1] + d[1] * t, o[2] + d[2] * t];
                            let along = (p[0] + p[1]) * 0.5;
                            along.rem_euclid(3.0) < 1.4 && p[2].rem_euclid(3.0) > 1.2
                        }
                    }
                    BoxKind::Pedestrian | BoxKind::Fixture => false,
                };
                if glass {
                    shade *= 0.35;
                }
                // Tyres, sills and the shadow under the body: the lowest 0.4 m of a
                // vehicle's sides is dark.
                if b.kind == BoxKind::Vehicle && axis != 2 && (z_rel + 1.0) * b.half[2] < 0.4 {
                    shade *= 0.15;
                }
                color = b.color.map(|c| c * shade);
            }
        }
        (best_t, color)
    }

    /// Distance and lit colour where downward ray `d` meets the ground, if nearer than
    /// `best_t`.
    fn ground(&self, d: &[f64; 3], best_t: f64) -> Option<(f64, [f32; 3])> {
        let (o, world, look, sun_az) = (self.o, self.world, self.look, self.sun_az);
        let pal = world.palette;
        let seed = world.seed;
        // Ground: z = curb height first (raised sidewalk/verge), then z = 0.
        let t1 = (world.curb_height - o[2]) / d[2];
        if t1 < best_t {
            let p1 = [o[0] + d[0] * t1, o[1] + d[1] * t1];
            let (s1, margin) = world.surface_and_margin(p1[0], p1[1]);
            let (t, c, lit) = if s1 != Surface::Road {
                (
                    t1,
                    raised_color(&pal, s1, p1, seed),
                    look.light_at(p1, sun_az),
                )
            } else {
                let t0 = -o[2] / d[2];
                let p0 = [o[0] + d[0] * t0, o[1] + d[1] * t0];
                let step = ((p0[0] - p1[0]).powi(2) + (p0[1] - p1[1]).powi(2)).sqrt();
                // Well inside the road at p1 means road at p0 too: skip the query.
                let s0 = if step < margin {
                    Surface::Road
                } else {
                    world.surface_at(p0[0], p0[1])
                };
                match s0 {
                    Surface::Road => (
                        t0,
                        road_color(world, look, p0, seed),
                        look.light_at(p0, sun_az),
                    ),
                    // The ray enters the curb's vertical face between the two.
                    _ => (t1, pal.curb.map(|c| c * 0.8), look.light_at(p1, sun_az)),
                }
            };
            if t < best_t {
                let light = self.ambient + self.direct * lit;
                Some((t, c.map(|c| c * light)))
            } else {
                None
            }
        } else {
            None
        }
    }
}

/// Colour of asphalt (with paint, worn as `look` says) at a ground point.
#[inline]
fn road_color(world: &World, look: &Appearance, p: [f64; 2], seed: u64) -> [f32; 3] {
    let grain = hash01(
        (p[0] / 0.03).floor() as i64,
        (p[1] / 0.03).floor() as i64,
        seed,
    );
    // The asphalt's noise is only evaluated where it shows: not under fresh paint.
    let asphalt = || {
        let pal = &world.palette;
        let patch = value_noise(p[0] / 0.7, p[1] / 0.7, seed ^ 7);
        let big = value_noise(p[0] / 6.0, p[1] / 6.0, seed ^ 11);
        let n = 1.0
            + pal.asphalt_noise * ((patch - 0.5) * 1.2 + (grain - 0.5) * 1.0 + (big - 0.5) * 0.8);
        pal.asphalt.map(|c| c * n * look.asphalt_at(p))
    };
    let Some(b) = world.paint_at(p[0], p[1]) else {
        return asphalt();
    };
    let k = b * (0.95 + 0.08 * grain);
    let paint = [
        k * look.paint_tint[0],
        k * look.paint_tint[1],
        k * 0.98 * look.paint_tint[2],
    ];
    let left = look.paint_at(p);
    // Fresh paint is exactly the paint (no rounding through the mix).
    if left >= 1.0 {
        return paint;
    }
    let asphalt = asphalt();
    [0, 1, 2].map(|c| asphalt[c] + (paint[c] - asphalt[c]) * left)
}

/// Colour of the raised surfaces (sidewalk paving, grass).
#[inline]
fn raised_color(pal: &super::world::Palette, s: Surface, p: [f64; 2], seed: u64) -> [f32; 3] {
    match s {
        Surface::Sidewalk => {
            let (fx, fy) = ((p[0] / 0.4).rem_euclid(1.0), (p[1] / 0.4).rem_euclid(1.0));
            let joint = fx < 0.05 || fy < 0.05;
            let tile = hash01(
                (p[0] / 0.4).floor() as i64,
                (p[1] / 0.4).floor() as i64,
                seed ^ 3,
            );
            let k = if joint { 0.75 } else { 0.92 + 0.16 * tile };
            pal.sidewalk.map(|c| c * k)
        }
        _ => {
            let n = value_noise(p[0] / 0.4, p[1] / 0.4, seed ^ 5);
            let g = hash01(
                (p[0] / 0.05).floor() as i64,
                (p[1] / 0.05).floor() as i64,
                seed ^ 9,
            );
            pal.grass.map(|c| c * (0.75 + 0.35 * n + 0.2 * g))
        }
    }
}
