//! Synthetic turntable scans of an analytic, non-symmetric closed surface with known poses, for
//! tests and benchmarks (so a fresh clone can check alignment without the shared fixtures).
//!
//! The surface is star-shaped: `|x| = r(x / |x|)` with `r` a bumpy ellipsoid; range images are
//! ray-cast through a pinhole sensor and get Gaussian noise along the ray.

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

use crate::io::{Scan, Sensor};

/// Settings of [`turntable_scans`].
#[derive(Debug, Clone, PartialEq)]
pub struct SynthParams {
    /// Number of scans evenly spread around one turn.
    pub scans: usize,
    /// Sensor width = height in pixels.
    pub resolution: u32,
    /// Noise sigma along the ray.
    pub noise: f64,
    /// Largest rotation error of the guesses, degrees.
    pub guess_deg: f64,
    /// Largest translation error of the guesses.
    pub guess_offset: f64,
    /// RNG seed.
    pub seed: u64,
}

impl Default for SynthParams {
    fn default() -> Self {
        SynthParams {
            scans: 12,
            resolution: 100,
            noise: 0.002,
            guess_deg: 1.5,
            guess_offset: 0.01,
            seed: 1,
        }
    }
}

/// Radius of the surface in direction `u` (unit vector).
pub fn radius(u: &Vector3<f64>) -> f64 {
    let (a, b, c) = (0.9, 0.6, 0.5);
    let ell = 1.0 / (u.x * u.x / (a * a) + u.y * u.y / (b * b) + u.z * u.z / (c * c)).sqrt();
    ell * (1.0 + 0.12 * (5.0 * u.x + 2.0 * u.y).sin() * (4.0 * u.z - u.y).cos() + 0.05 * u.y * u.x)
}

/// Signed "distance-like" function: negative inside.
pub fn implicit(p: &Point3<f64>) -> f64 {
    let r = p.coords.norm();
    if r < 1e-9 {
        return -1.0;
    }
    r - radius(&(p.coords / r))
}

/// The synthetic sensor of a given resolution (fixture-like field of view).
pub fn sensor(resolution: u32) -> Sensor {
    let f = resolution as f64 * 1.75;
    Sensor {
        width: resolution,
        height: resolution,
        fx: f,
        fy: f,
        cx: (resolution as f64 - 1.0) / 2.0,
        cy: (resolution as f64 - 1.0) / 2.0,
    }
}

/// True sensor-to-world pose of the scan at turntable angle `deg` (turntable axis = world y).
pub fn true_pose(deg: f64) -> Isometry3<f64> {
    let eye = Point3::new(0.35, -0.75, -3.3);
    // Sensor looks at the origin, y down.
    let z = (Point3::origin() - eye).normalize();
    let up = Vector3::new(0.0, 1.0, 0.0);
    let x = up.cross(&z).normalize();
    let y = z.cross(&x);
    let rot = Rotation3::from_basis_unchecked(&[x, y, z]);
    let mount = Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&rot),
    );
    let turn = Isometry3::rotation(Vector3::y() * deg.to_radians());
    turn * mount
}

/// Ray-casts one range image: points in the sensor frame.
pub fn range_image(
    pose: &Isometry3<f64>,
    sensor: &Sensor,
    noise: f64,
    seed: u64,
) -> Vec<Point3<f64>> {
    let origin = Point3::from(pose.translation.vector);
    let rows: Vec<Vec<Point3<f64>>> = (0..sensor.height)
        .into_par_iter()
        .map(|v| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ ((v as u64) << 32));
            let normal = Normal::new(0.0, noise.max(1e-300)).expect("positive sigma");
            let mut row = Vec::new();
            for u in 0..sensor.width {
                let dir_s = Vector3::new(
                    (u as f64 - sensor.cx) / sensor.fx,
                    (v as f64 - sensor.cy) / sensor.fy,
                    1.0,
                );
                let dir = (pose.rotation * dir_s).normalize();
                // Bounding sphere of radius 1.2 around the origin.
                let b = origin.coords.dot(&dir);
                let c = origin.coords.norm_squared() - 1.44;
                let disc = b * b - c;
                if disc <= 0.0 {
                    continue;
                }
                let (t0, t1) = (-b - disc.sqrt(), -b + disc.sqrt());
                let step = 0.01;
                let mut t = t0.max(0.0);
                let mut prev = implicit(&(origin + dir * t));
                let mut hit = None;
                while t < t1 {
                    let tn = t + step;
                    let val = implicit(&(origin + dir * tn));
                    if prev > 0.0 && val <= 0.0 {
                        let (mut lo, mut hi) = (t, tn);
                        for _ in 0..40 {
                            let mid = 0.5 * (lo + hi);
                            if implicit(&(origin + dir * mid)) > 0.0 {
                                lo = mid;
                            } else {
                                hi = mid;
                            }
                        }
                        hit = Some(0.5 * (lo + hi));
                        break;
                    }
                    prev = val;
                    t = tn;
                }
                if let Some(t) = hit {
                    let len = dir_s.norm();
                    let t = t + if noise > 0.0 {
                        normal.sample(&mut rng)
                    } else {
                        0.0
                    };
                    row.push(Point3::from(dir_s / len * t));
                }
            }
            row
        })
        .collect();
    rows.into_iter().flatten().collect()
}

/// Random rigid perturbation with rotation angle up to `deg` and offset up to `offset`.
pub fn perturb(
    pose: &Isometry3<f64>,
    deg: f64,
    offset: f64,
    rng: &mut ChaCha8Rng,
) -> Isometry3<f64> {
    let axis = Vector3::new(
        rng.random::<f64>() - 0.5,
        rng.random::<f64>() - 0.5,
        rng.random::<f64>() - 0.5,
    )
    .normalize();
    let angle = deg.to_radians() * rng.random_range(0.5..1.0);
    let dir = Vector3::new(
        rng.random::<f64>() - 0.5,
        rng.random::<f64>() - 0.5,
        rng.random::<f64>() - 0.5,
    )
    .normalize();
    let delta = Isometry3::from_parts(
        Translation3::from(dir * offset * rng.random_range(0.5..1.0)),
        UnitQuaternion::from_scaled_axis(axis * angle),
    );
    delta * pose
}

/// Synthetic scans (with perturbed guesses) and their true poses.
pub fn turntable_scans(params: &SynthParams) -> (Vec<Scan>, Vec<Isometry3<f64>>, Sensor) {
    let sensor = sensor(params.resolution);
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let mut scans = Vec::new();
    let mut truth = Vec::new();
    for k in 0..params.scans {
        let deg = 360.0 * k as f64 / params.scans as f64;
        let pose = true_pose(deg);
        let points = range_image(
            &pose,
            &sensor,
            params.noise,
            params.seed.wrapping_add(k as u64 * 7919),
        );
        let guess = perturb(&pose, params.guess_deg, params.guess_offset, &mut rng);
        scans.push(Scan {
            path: format!("synthetic/scan{k:03}.ply").into(),
            points,
            guess,
            turntable_deg: deg,
        });
        truth.push(pose);
    }
    (scans, truth, sensor)
}

/// Renders a checkerboard photograph through a distorted camera (`supersample^2` samples per
/// pixel, light grey background, 8-bit grey with seeded noise of `noise` in `[0, 1]` units).
/// Board coordinates: inner corner `(c, r)` at `(c, r, 0) * square`; the squares around the
/// inner corners are drawn, so the outer squares end at `-square` and `columns * square`.
pub fn board_image(
    cam: &crate::calibrate::Intrinsics,
    board_to_camera: &Isometry3<f64>,
    board: &crate::calibrate::Checkerboard,
    supersample: u32,
    noise: f64,
    seed: u64,
) -> image::GrayImage {
    let inv = board_to_camera.inverse();
    let [cols, rows] = board.inner_corners;
    let sq = board.square_m;
    let ss = supersample.max(1);
    let mut img = image::GrayImage::new(cam.width, cam.height);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let normal = Normal::new(0.0, noise.max(1e-300)).expect("positive sigma");
    for v in 0..cam.height {
        for u in 0..cam.width {
            let mut acc = 0.0;
            for sy in 0..ss {
                for sx in 0..ss {
                    let px = u as f64 - 0.5 + (sx as f64 + 0.5) / ss as f64;
                    let py = v as f64 - 0.5 + (sy as f64 + 0.5) / ss as f64;
                    // Undistort the pixel (fixed point), cast the ray onto the board plane.
                    let (xd, yd) = ((px - cam.cx) / cam.fx, (py - cam.cy) / cam.fy);
                    let (mut x, mut y) = (xd, yd);
                    for _ in 0..12 {
                        let (fx, fy) = cam.distort(x, y);
                        x += xd - fx;
                        y += yd - fy;
                    }
                    let o = inv * Point3::origin();
                    let d = inv.rotation * Vector3::new(x, y, 1.0);
                    let val = if d.z.abs() < 1e-12 {
                        0.9
                    } else {
                        let t = -o.z / d.z;
                        let bx = (o.x + t * d.x) / sq;
                        let by = (o.y + t * d.y) / sq;
                        if t <= 0.0
                            || bx < -1.0
                            || by < -1.0
                            || bx > cols as f64
                            || by > rows as f64
                        {
                            0.9
                        } else if (bx.floor() as i64 + by.floor() as i64).rem_euclid(2) == 0 {
                            0.03
                        } else {
                            0.9
                        }
                    };
                    acc += val;
                }
            }
            let lin = acc / (ss * ss) as f64
                + if noise > 0.0 {
                    normal.sample(&mut rng)
                } else {
                    0.0
                };
            let lin = lin.clamp(0.0, 1.0);
            let srgb = if lin <= 0.003_130_8 {
                12.92 * lin
            } else {
                1.055 * lin.powf(1.0 / 2.4) - 0.055
            };
            img.put_pixel(u, v, image::Luma([(srgb * 255.0).round() as u8]));
        }
    }
    img
}

/// Board poses for a synthetic calibration set: tilted 15-35 degrees, 0.6-0.8 away, the board's
/// centre up to `spread` (scene units) off the optical axis sideways and `0.75 spread` up or down
/// (0.06 keeps a 9 x 6 board of 0.035 squares inside a 320 x 240, f = 440 frame; larger values
/// push boards partly out of the frame, which is what constrains the distortion).
pub fn board_poses(
    count: usize,
    board: &crate::calibrate::Checkerboard,
    spread: f64,
    seed: u64,
) -> Vec<Isometry3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let [cols, rows] = board.inner_corners;
    let centre = Vector3::new(
        (cols as f64 - 1.0) * board.square_m / 2.0,
        (rows as f64 - 1.0) * board.square_m / 2.0,
        0.0,
    );
    (0..count)
        .map(|_| {
            let axis =
                Vector3::new(rng.random::<f64>() - 0.5, rng.random::<f64>() - 0.5, 0.0).normalize();
            let tilt = rng.random_range(15.0f64..35.0).to_radians();
            let spin = rng.random_range(-0.4..0.4);
            let rot = UnitQuaternion::from_scaled_axis(axis * tilt)
                * UnitQuaternion::from_scaled_axis(Vector3::z() * spin);
            let at = Vector3::new(
                rng.random_range(-spread..spread),
                rng.random_range(-0.75 * spread..0.75 * spread),
                rng.random_range(0.6..0.8),
            );
            // Place the board's centre at `at`.
            Isometry3::from_parts(Translation3::from(at - rot * centre), rot)
        })
        .collect()
}
