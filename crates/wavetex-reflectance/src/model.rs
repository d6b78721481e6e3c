//! The per-point reflection models as small pure functions, and the shading geometry they need.
//!
//! - Diffuse (Lambertian): `I_d = K_d * E * cos(theta_i)`.
//! - Specular (simplified Torrance–Sparrow): `I_s = K_s * E * exp(-alpha^2 / (2 sigma^2)) / cos(theta_r)`.
//!
//! `E` is the irradiance a surface facing the light receives ([`irradiance`]): intensity / d^2 for
//! a point light, the intensity for a directional one.

use nalgebra::{Point3, Vector3};
use wavetex_geometry::Light;

/// Smallest `cos(theta_r)` used in the `1 / cos(theta_r)` factor of the specular model. Views
/// more grazing than this are clamped (and excluded from fitting by [`crate::FitParams`]).
pub const MIN_COS_R: f64 = 0.05;

/// Angles between the normal `n`, the light direction `l` and the view direction `v` at a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShadingGeometry {
    /// `cos(theta_i) = n . l`.
    pub cos_i: f64,
    /// `cos(theta_r) = n . v`.
    pub cos_r: f64,
    /// Angle (radians, in `[0, pi]`) between `n` and the half vector `(l + v) / |l + v|`.
    pub alpha: f64,
}

/// `x / |x|`, or `None` when `x` is zero or not finite.
pub fn unit(x: &Vector3<f64>) -> Option<Vector3<f64>> {
    let n = x.norm();
    if n.is_finite() && n > 1e-300 {
        let u = x / n;
        if u.iter().all(|c| c.is_finite()) {
            return Some(u);
        }
    }
    None
}

/// Angle between two unit vectors, accurate near 0 and pi.
fn angle_between(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}

impl ShadingGeometry {
    /// Geometry from a normal, the direction toward the light and the direction toward the
    /// viewer (none needs to be unit). `None` when any of them is zero or not finite. When `l`
    /// and `v` are opposite (no half vector) `alpha` is `pi / 2`.
    pub fn new(n: &Vector3<f64>, l: &Vector3<f64>, v: &Vector3<f64>) -> Option<Self> {
        let n = unit(n)?;
        let l = unit(l)?;
        let v = unit(v)?;
        let alpha = match unit(&(l + v)) {
            Some(h) => angle_between(&n, &h),
            None => std::f64::consts::FRAC_PI_2,
        };
        Some(Self {
            cos_i: n.dot(&l),
            cos_r: n.dot(&v),
            alpha,
        })
    }

    /// Geometry of surface point `p` with normal `n` seen from `camera_center` under `light`,
    /// together with the irradiance `E`. `None` when degenerate or when `E` is not finite.
    pub fn at(
        p: &Point3<f64>,
        n: &Vector3<f64>,
        camera_center: &Point3<f64>,
        light: &Light,
    ) -> Option<(Self, [f64; 3])> {
        let (l, e) = irradiance(light, p);
        if !e.iter().all(|x| x.is_finite()) {
            return None;
        }
        let g = Self::new(n, &l, &(camera_center - p))?;
        Some((g, e))
    }
}

/// Unit direction from `p` toward the light and the irradiance `E` per channel
/// (intensity / d^2 for a point light, the intensity for a directional light).
pub fn irradiance(light: &Light, p: &Point3<f64>) -> (Vector3<f64>, [f64; 3]) {
    light.incident(p)
}

/// Lambertian radiance `K_d * E * max(cos(theta_i), 0)` per channel.
pub fn lambert(kd: [f64; 3], e: [f64; 3], cos_i: f64) -> [f64; 3] {
    let c = if cos_i > 0.0 { cos_i } else { 0.0 };
    [kd[0] * e[0] * c, kd[1] * e[1] * c, kd[2] * e[2] * c]
}

/// The scalar specular lobe `exp(-alpha^2 / (2 sigma^2)) / max(cos(theta_r), MIN_COS_R)`;
/// zero when the point faces away from the viewer or `sigma` is not positive.
pub fn specular_lobe(sigma: f64, alpha: f64, cos_r: f64) -> f64 {
    if cos_r <= 0.0 || sigma.is_nan() || sigma <= 0.0 || !alpha.is_finite() {
        return 0.0;
    }
    (-alpha * alpha / (2.0 * sigma * sigma)).exp() / cos_r.max(MIN_COS_R)
}

/// Torrance–Sparrow radiance from shading geometry: `K_s * E * lobe`, zero where the point is
/// unlit (`cos(theta_i) <= 0`) or faces away from the viewer.
pub fn torrance_sparrow_geom(
    ks: [f64; 3],
    sigma: f64,
    e: [f64; 3],
    g: &ShadingGeometry,
) -> [f64; 3] {
    if g.cos_i <= 0.0 {
        return [0.0; 3];
    }
    let s = specular_lobe(sigma, g.alpha, g.cos_r);
    [ks[0] * e[0] * s, ks[1] * e[1] * s, ks[2] * e[2] * s]
}

/// Torrance–Sparrow radiance `K_s * E * exp(-alpha^2 / (2 sigma^2)) / cos(theta_r)` for normal
/// `n`, direction toward the light `l` and toward the viewer `v` (any length). Zero for
/// degenerate vectors, unlit points or points facing away from the viewer.
pub fn torrance_sparrow(
    ks: [f64; 3],
    sigma: f64,
    e: [f64; 3],
    n: &Vector3<f64>,
    l: &Vector3<f64>,
    v: &Vector3<f64>,
) -> [f64; 3] {
    match ShadingGeometry::new(n, l, v) {
        Some(g) => torrance_sparrow_geom(ks, sigma, e, &g),
        None => [0.0; 3],
    }
}
