//! Cameras and lights around the turntable of a capture, for render sequences (`wavetex render
//! --orbit`) and the viewer.
//!
//! [`Turntable::estimate`] recovers the turntable from the captured camera centres: the axis is
//! the normal of the plane through them (least squares), its position the centre of the circle
//! they lie on, and the *origin* the point of the axis nearest the object centre. With fewer than
//! three views, or centres on a line, the axis is the first camera's up direction through the
//! object centre.
//!
//! Conventions (degrees):
//! - **azimuth** is the angle about the axis, 0 at the first captured camera, growing in the
//!   direction the capture turns (increasing `turntable_deg` when the views carry it, otherwise
//!   from the first view toward the second);
//! - **elevation** is the angle above the plane through the origin perpendicular to the axis,
//!   positive toward the first camera's image up;
//! - a **light** at azimuth `A` and elevation `E` ([`Turntable::light_at`]) is measured from the
//!   *camera's* azimuth: it turns with the camera, like a turntable's studio light, so `A = 0`
//!   puts it on the camera's side; a point light sits at the distance of the template light
//!   from the origin, with its intensity.
//!
//! [`Turntable::orbit_camera`] turns a camera rigidly about the axis (distance, elevation,
//! intrinsics and roll kept); [`Turntable::camera_at`] then tilts it to an elevation and moves
//! it along the line to the origin, for the viewer's free camera.

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use wavetex_geometry::{Camera, Light};

use crate::interp::Condition;

/// The turntable of a capture: an axis line, an origin on it and the azimuth reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Turntable {
    /// Point of the axis nearest the object centre.
    pub origin: Point3<f64>,
    /// Axis direction, oriented so that positive rotations follow the capture.
    pub axis: Unit<Vector3<f64>>,
    /// Up: `axis` or its opposite, on the side of the first camera's image up.
    pub up: Unit<Vector3<f64>>,
    /// Azimuth 0: from the origin toward the first camera, perpendicular to the axis.
    pub reference: Unit<Vector3<f64>>,
    /// Turntable angle of the first captured view, when every captured view has one: the
    /// turntable angle of azimuth `a` is `first_deg + a`.
    pub first_deg: Option<f64>,
}

/// The first camera's image-up direction in world coordinates.
fn camera_up(camera: &Camera) -> Vector3<f64> {
    camera.world_to_camera.rotation.inverse() * Vector3::new(0.0, -1.0, 0.0)
}

/// Unit part of `v` perpendicular to `axis`, if it is not (nearly) along it.
fn perpendicular(v: &Vector3<f64>, axis: &Vector3<f64>) -> Option<Unit<Vector3<f64>>> {
    let p = v - axis * axis.dot(v);
    Unit::try_new(p, 1e-9 * v.norm().max(1e-300))
}

/// Least-squares plane normal and circle centre of `pts` (at least three, not on a line).
fn fit_circle(pts: &[Point3<f64>]) -> Option<(Unit<Vector3<f64>>, Point3<f64>)> {
    if pts.len() < 3 {
        return None;
    }
    let n = pts.len() as f64;
    let mean = pts.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let mut cov = Matrix3::zeros();
    for p in pts {
        let d = p.coords - mean;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let (lo, mid, hi) = (order[0], order[1], order[2]);
    if eig.eigenvalues[mid] <= 1e-12 * eig.eigenvalues[hi].max(1e-300) {
        return None; // on a line (or one point)
    }
    let normal = Unit::new_normalize(eig.eigenvectors.column(lo).into_owned());
    let u = eig.eigenvectors.column(hi).into_owned().normalize();
    let v = normal.cross(&u);
    // u^2 + v^2 = 2 a u + 2 b v + c, linear least squares in (a, b, c).
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for p in pts {
        let d = p.coords - mean;
        let (x, y) = (d.dot(&u), d.dot(&v));
        let row = Vector3::new(2.0 * x, 2.0 * y, 1.0);
        ata += row * row.transpose();
        atb += row * (x * x + y * y);
    }
    let centre = match ata.lu().solve(&atb) {
        Some(s) if s.x.is_finite() && s.y.is_finite() => mean + u * s.x + v * s.y,
        _ => mean,
    };
    Some((normal, Point3::from(centre)))
}

/// Angle in degrees of `v` about `axis` from `reference` (right-handed), in `(-180, 180]`.
fn signed_angle(reference: &Vector3<f64>, v: &Vector3<f64>, axis: &Vector3<f64>) -> f64 {
    reference
        .cross(v)
        .dot(axis)
        .atan2(reference.dot(v))
        .to_degrees()
}

impl Turntable {
    /// The turntable of `captured` (camera centres and turntable angles, in view order; not
    /// empty), whose first view was taken by `first_camera`, around the object centre
    /// `object_center`.
    pub fn estimate(
        captured: &[Condition],
        first_camera: &Camera,
        object_center: &Point3<f64>,
    ) -> Turntable {
        let cam_up = camera_up(first_camera);
        let centres: Vec<Point3<f64>> = captured.iter().map(|c| c.camera_center).collect();
        let first = captured
            .first()
            .map_or(first_camera.center(), |c| c.camera_center);
        let (mut axis, on_axis) = match fit_circle(&centres) {
            Some((n, c)) => (n, c),
            None => (
                Unit::try_new(cam_up, 1e-12).unwrap_or(Vector3::y_axis()),
                *object_center,
            ),
        };
        // Orient the axis with the capture: by turntable angles where known, else by order.
        let first_deg =
            if !captured.is_empty() && captured.iter().all(|c| c.turntable_deg.is_some()) {
                captured[0].turntable_deg
            } else {
                None
            };
        let reference0 = perpendicular(&(first - on_axis), &axis);
        if let Some(r0) = reference0 {
            let mut vote = 0.0;
            for c in captured.iter().skip(1) {
                let Some(r) = perpendicular(&(c.camera_center - on_axis), &axis) else {
                    continue;
                };
                let a = signed_angle(&r0, &r, &axis);
                let expected = match (first_deg, c.turntable_deg) {
                    (Some(d0), Some(d)) => {
                        let e = (d - d0).rem_euclid(360.0);
                        if e > 180.0 {
                            e - 360.0
                        } else {
                            e
                        }
                    }
                    // No angles: positive from the first view to the next.
                    _ => 1.0,
                };
                vote += a * expected;
                if first_deg.is_none() {
                    break;
                }
            }
            if vote < 0.0 {
                axis = -axis;
            }
        }
        // Origin: the point of the axis nearest the object centre.
        let origin = on_axis + axis.into_inner() * axis.dot(&(object_center - on_axis));
        let up = if axis.dot(&cam_up) >= 0.0 {
            axis
        } else {
            -axis
        };
        let reference = perpendicular(&(first - origin), &axis)
            .or_else(|| {
                perpendicular(
                    &first_camera
                        .world_to_camera
                        .rotation
                        .inverse()
                        .transform_vector(&Vector3::z()),
                    &axis,
                )
            })
            .unwrap_or_else(|| perpendicular(&Vector3::x(), &axis).unwrap_or(Vector3::z_axis()));
        Turntable {
            origin,
            axis,
            up,
            reference,
            first_deg,
        }
    }

    /// The rigid motion turning the world by `deg` about the axis.
    fn turn(&self, deg: f64) -> Isometry3<f64> {
        self.rotation_about(&self.axis, deg)
    }

    fn rotation_about(&self, axis: &Unit<Vector3<f64>>, deg: f64) -> Isometry3<f64> {
        let rot = UnitQuaternion::from_axis_angle(axis, deg.to_radians());
        let o = self.origin.coords;
        Isometry3::from_parts(Translation3::from(o - rot * o), rot)
    }

    /// Azimuth of `p` in degrees, in `[0, 360)`.
    pub fn azimuth(&self, p: &Point3<f64>) -> f64 {
        signed_angle(&self.reference, &(p - self.origin), &self.axis).rem_euclid(360.0)
    }

    /// Elevation of `p` in degrees.
    pub fn elevation(&self, p: &Point3<f64>) -> f64 {
        let d = p - self.origin;
        (self.up.dot(&d) / d.norm().max(1e-300))
            .clamp(-1.0, 1.0)
            .asin()
            .to_degrees()
    }

    /// Turntable angle of a view at azimuth `deg` (for the residual interpolation).
    pub fn turntable_deg(&self, deg: f64) -> Option<f64> {
        self.first_deg.map(|d0| (d0 + deg).rem_euclid(360.0))
    }

    /// `camera` turned rigidly by `deg` about the axis (same distance, elevation, intrinsics).
    pub fn orbit_camera(&self, camera: &Camera, deg: f64) -> Camera {
        let mut c = *camera;
        if deg != 0.0 {
            c.world_to_camera = camera.world_to_camera * self.turn(deg).inverse();
        }
        c
    }

    /// `light` turned with a camera by `deg` about the axis.
    pub fn orbit_light(&self, light: &Light, deg: f64) -> Light {
        let t = self.turn(deg);
        match *light {
            Light::Point {
                position,
                intensity,
            } => Light::Point {
                position: t * position,
                intensity,
            },
            Light::Directional {
                direction,
                intensity,
            } => Light::Directional {
                direction: t.rotation * direction,
                intensity,
            },
        }
    }

    /// `camera` (a captured one, at azimuth 0) turned to azimuth `azimuth`, tilted to elevation
    /// `elevation` (clamped to ±89°) and moved along the line to the origin to `distance` from
    /// it; each step is skipped when it would not move the camera, so `camera_at` of the
    /// camera's own elevation and distance is [`Turntable::orbit_camera`].
    pub fn camera_at(
        &self,
        camera: &Camera,
        azimuth: f64,
        elevation: f64,
        distance: f64,
    ) -> Camera {
        let mut c = self.orbit_camera(camera, azimuth);
        let centre = c.center();
        let el0 = self.elevation(&centre);
        let delta = elevation.clamp(-89.0, 89.0) - el0;
        if delta != 0.0 && elevation != el0 {
            let radial = centre - self.origin;
            if let Some(h) = Unit::try_new(radial.cross(&self.up), 1e-12) {
                c.world_to_camera *= self.rotation_about(&h, delta).inverse();
            }
        }
        let centre = c.center();
        let d0 = (centre - self.origin).norm();
        if distance.is_finite() && distance > 0.0 && distance != d0 && d0 > 0.0 {
            let moved = self.origin + (centre - self.origin) * (distance / d0);
            let rot = c.world_to_camera.rotation;
            c.world_to_camera =
                Isometry3::from_parts(Translation3::from(-(rot * moved.coords)), rot);
        }
        c
    }

    /// The light at azimuth `azimuth` (from the camera's azimuth `camera_azimuth`) and elevation
    /// `elevation` (module docs), of the kind, intensity and (point light) distance from the
    /// origin of `template`.
    pub fn light_at(
        &self,
        template: &Light,
        camera_azimuth: f64,
        azimuth: f64,
        elevation: f64,
    ) -> Light {
        let flat =
            UnitQuaternion::from_axis_angle(&self.axis, (camera_azimuth + azimuth).to_radians())
                * self.reference.into_inner();
        let el = elevation.to_radians();
        let dir = Unit::new_normalize(flat * el.cos() + self.up.into_inner() * el.sin());
        match *template {
            Light::Point {
                position,
                intensity,
            } => Light::Point {
                position: self.origin + dir.into_inner() * (position - self.origin).norm(),
                intensity,
            },
            Light::Directional { intensity, .. } => Light::Directional {
                direction: dir,
                intensity,
            },
        }
    }

    /// Azimuth (relative to the camera at `camera_center`) and elevation of `light` in degrees.
    pub fn light_angles(&self, light: &Light, camera_center: &Point3<f64>) -> (f64, f64) {
        let p = match *light {
            Light::Point { position, .. } => position,
            Light::Directional { direction, .. } => self.origin + direction.into_inner(),
        };
        let az = (self.azimuth(&p) - self.azimuth(camera_center)).rem_euclid(360.0);
        (if az > 180.0 { az - 360.0 } else { az }, self.elevation(&p))
    }
}

/// `camera` with its image resized to `width x height`, the intrinsics scaled with it (the
/// same field of view; pixel centres at integers).
pub fn resize_camera(camera: &Camera, width: u32, height: u32) -> Camera {
    let (sx, sy) = (
        f64::from(width) / f64::from(camera.width.max(1)),
        f64::from(height) / f64::from(camera.height.max(1)),
    );
    Camera {
        width,
        height,
        fx: camera.fx * sx,
        fy: camera.fy * sy,
        cx: (camera.cx + 0.5) * sx - 0.5,
        cy: (camera.cy + 0.5) * sy - 0.5,
        world_to_camera: camera.world_to_camera,
    }
}

/// A camera at `eye` looking at `target` with `up` toward the image top and a focal length
/// that fits a sphere of `radius` around `target` into the smaller image side with a margin;
/// for a model without its capture's cameras (the viewer).
pub fn framing_camera(
    width: u32,
    height: u32,
    eye: Point3<f64>,
    target: Point3<f64>,
    up: Vector3<f64>,
    radius: f64,
) -> Camera {
    let d = (eye - target).norm().max(1e-9);
    let half = (radius / d).clamp(1e-6, 0.99).asin() * 1.15;
    let f = 0.5 * f64::from(width.min(height)) / half.tan();
    Camera::look_at(width, height, f, eye, target, up)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` cameras `step` degrees apart about +y; turntable angles `deg_step` apart, if given.
    fn ring_with(n: usize, step: f64, deg_step: Option<f64>) -> (Vec<Camera>, Vec<Condition>) {
        let target = Point3::new(0.1, -0.2, 0.05);
        let cams: Vec<Camera> = (0..n)
            .map(|k| {
                let a = (step * k as f64).to_radians();
                let eye = target + Vector3::new(3.0 * a.sin(), 1.0, 3.0 * a.cos());
                Camera::look_at(64, 48, 80.0, eye, target, -Vector3::y())
            })
            .collect();
        let conds = cams
            .iter()
            .enumerate()
            .map(|(k, c)| Condition {
                camera_center: c.center(),
                light: Light::Point {
                    position: c.center() + Vector3::new(-1.0, 1.0, 0.0),
                    intensity: [1.0; 3],
                },
                turntable_deg: deg_step.map(|d| d * k as f64),
            })
            .collect();
        (cams, conds)
    }

    fn ring(n: usize, step: f64, with_deg: bool) -> (Vec<Camera>, Vec<Condition>) {
        ring_with(n, step, with_deg.then_some(step))
    }

    fn close(a: &Camera, b: &Camera) -> f64 {
        let ma = a.world_to_camera.to_homogeneous();
        let mb = b.world_to_camera.to_homogeneous();
        (ma - mb).abs().max()
    }

    #[test]
    fn orbit_reproduces_the_captured_ring() {
        for with_deg in [true, false] {
            let (cams, conds) = ring(12, 30.0, with_deg);
            let t = Turntable::estimate(&conds, &cams[0], &Point3::new(0.1, -0.2, 0.05));
            for (k, cam) in cams.iter().enumerate() {
                let o = t.orbit_camera(&cams[0], 30.0 * k as f64);
                assert!(close(&o, cam) < 1e-9, "view {k}: {}", close(&o, cam));
                assert!((t.azimuth(&cam.center()) - (30.0 * k as f64)).abs() % 360.0 < 1e-6);
            }
            assert_eq!(t.turntable_deg(45.0), with_deg.then_some(45.0));
            assert!(t.up.dot(&Vector3::y()).abs() > 0.999999);
            assert!(t.up.dot(&camera_up(&cams[0])) > 0.0);
        }
    }

    #[test]
    fn orbit_follows_the_turntable_angles() {
        // Cameras turning clockwise about +y while the turntable angles grow: the axis is -y,
        // so positive azimuths follow the angles.
        let (cams, conds) = ring_with(8, -45.0, Some(45.0));
        let t = Turntable::estimate(&conds, &cams[0], &Point3::new(0.1, -0.2, 0.05));
        assert!(t.axis.dot(&Vector3::y()) < -0.999999);
        assert!(t.up.dot(&Vector3::y()) > 0.999999);
        let o = t.orbit_camera(&cams[0], 45.0);
        assert!(close(&o, &cams[1]) < 1e-9);
        assert!((t.azimuth(&cams[1].center()) - 45.0).abs() < 1e-6);
        assert_eq!(t.turntable_deg(90.0), Some(90.0));
        // Without angles, the order decides: view 1 is at +45.
        let (cams, mut conds) = ring_with(8, -45.0, None);
        conds.iter_mut().for_each(|c| c.turntable_deg = None);
        let t = Turntable::estimate(&conds, &cams[0], &Point3::new(0.1, -0.2, 0.05));
        assert!((t.azimuth(&cams[1].center()) - 45.0).abs() < 1e-6);
        assert_eq!(t.turntable_deg(90.0), None);
    }

    #[test]
    fn elevation_distance_and_lights() {
        let (cams, conds) = ring(12, 30.0, true);
        let target = Point3::new(0.1, -0.2, 0.05);
        let t = Turntable::estimate(&conds, &cams[0], &target);
        let el0 = (1.0f64 / 3.0).atan().to_degrees();
        assert!((t.elevation(&cams[0].center()) - el0).abs() < 1e-9);
        // Own elevation and distance: the orbit camera exactly.
        let d0 = (cams[0].center() - target).norm();
        let same = t.camera_at(&cams[0], 60.0, t.elevation(&cams[2].center()), d0);
        assert!(close(&same, &t.orbit_camera(&cams[0], 60.0)) < 1e-12);
        let c = t.camera_at(&cams[0], 90.0, 40.0, 2.0);
        assert!((t.elevation(&c.center()) - 40.0).abs() < 1e-9);
        assert!(((c.center() - target).norm() - 2.0).abs() < 1e-9);
        assert!((t.azimuth(&c.center()) - 90.0).abs() < 1e-9);
        // The camera still looks at the target.
        let (u, v, _) = c.project(&target).expect("in front");
        assert!(
            (u - c.cx).abs() < 1e-6 && (v - c.cy).abs() < 1e-6,
            "{u} {v}"
        );
        // Lights: angles round-trip, and the captured light's own angles give it back.
        let l = t.light_at(&conds[0].light, 90.0, -30.0, 20.0);
        let (a, e) = t.light_angles(&l, &c.center());
        assert!(
            (a + 30.0).abs() < 1e-9 && (e - 20.0).abs() < 1e-9,
            "{a} {e}"
        );
        let (a0, e0) = t.light_angles(&conds[0].light, &cams[0].center());
        let back = t.light_at(&conds[0].light, 0.0, a0, e0);
        match (back, conds[0].light) {
            (Light::Point { position: p, .. }, Light::Point { position: q, .. }) => {
                assert!((p - q).norm() < 1e-9, "{p} {q}")
            }
            _ => panic!("kind changed"),
        }
    }

    #[test]
    fn one_view_uses_the_camera_up() {
        let (cams, conds) = ring(1, 0.0, false);
        let target = Point3::new(0.1, -0.2, 0.05);
        let t = Turntable::estimate(&conds, &cams[0], &target);
        assert!((t.origin - target).norm() < 1e-12);
        // The camera looks down at the target, so its up is tilted from y; the axis is it.
        assert!(t.axis.dot(&Vector3::y()) > 0.9);
        let o = t.orbit_camera(&cams[0], 360.0);
        assert!(close(&o, &cams[0]) < 1e-9);
    }

    #[test]
    fn resize_keeps_the_field_of_view() {
        let (cams, _) = ring(1, 0.0, false);
        let r = resize_camera(&cams[0], 128, 96);
        let p = Point3::new(0.5, 0.1, 0.0);
        let (u0, v0, _) = cams[0].project(&p).unwrap();
        let (u1, v1, _) = r.project(&p).unwrap();
        assert!(((u0 + 0.5) * 2.0 - (u1 + 0.5)).abs() < 1e-9);
        assert!(((v0 + 0.5) * 2.0 - (v1 + 0.5)).abs() < 1e-9);
    }
}
