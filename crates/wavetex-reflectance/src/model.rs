//! The per-point reflection models as small pure functions, and the shading geometry they need.
//!
//! - Diffuse (Lambertian): `I_d = K_d * E * cos(theta_i)`.
//! - Specular (simplified Torrance–Sparrow, the paper's): `I_s = K_s * E * exp(-alpha^2 / (2 sigma^2)) / cos(theta_r)`.
//! - Specular (GGX microfacet, [`SpecularModel::Ggx`]): `I_s = K_s * E * F(theta_d) / F0 * D(alpha) *
//!   G2 / (4 cos(theta_r))` with the GGX distribution `D = a^2 / (pi (cos^2(alpha) (a^2 - 1) + 1)^2)`,
//!   the separable Smith shadowing `G2 = G1(cos theta_i) G1(cos theta_r)`,
//!   `G1(x) = 2x / (x + sqrt(a^2 + (1 - a^2) x^2))`, and Schlick's Fresnel
//!   `F = F0 + (1 - F0) (1 - cos theta_d)^5` of a dielectric (`F0` = [`GGX_F0`], which only shapes
//!   the curve): `K_s` is the specular reflectance at normal incidence (about `F0` for a clean
//!   dielectric; coloured or scaled by the white reference's gain otherwise). The roughness `a`
//!   takes the place of `sigma` in [`crate::Parameters`].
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
    /// `cos(theta_d) = l . h`, the angle between the light and the half vector (Fresnel); 0
    /// when there is no half vector.
    pub cos_d: f64,
}

/// Which specular lobe a model uses (stored in the model file).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpecularModel {
    /// The paper's simplified Torrance–Sparrow lobe; `sigma` is the lobe width in radians.
    #[default]
    TorranceSparrow,
    /// GGX with Smith shadowing and Schlick's Fresnel; `sigma` holds the GGX roughness `a`.
    Ggx,
}

/// Reflectance at normal incidence of the dielectric the GGX lobe's Fresnel term assumes
/// (refractive index 1.5).
pub const GGX_F0: f64 = 0.04;

fn smith_g1(a2: f64, x: f64) -> (f64, f64) {
    // G1 and dG1 / d(a^2).
    let s = (a2 + (1.0 - a2) * x * x).max(0.0).sqrt();
    let den = x + s;
    if den <= 0.0 || s <= 0.0 {
        return (0.0, 0.0);
    }
    let g = 2.0 * x / den;
    let dg = -x * (1.0 - x * x) / (s * den * den);
    (g, dg)
}

/// The GGX lobe `F / F0 * D * G2 / (4 cos(theta_r))` for roughness `a` and its derivative with
/// respect to `ln(a)`; zero where the point is unlit or faces away from the viewer.
pub fn ggx_lobe_dt(a: f64, g: &ShadingGeometry) -> (f64, f64) {
    if g.cos_i <= 0.0 || g.cos_r <= 0.0 || a.is_nan() || a <= 0.0 || !g.alpha.is_finite() {
        return (0.0, 0.0);
    }
    let a2 = a * a;
    let ch = g.alpha.cos().max(0.0);
    let x = ch * ch;
    let den = x * (a2 - 1.0) + 1.0;
    let d = a2 / (std::f64::consts::PI * den * den);
    let dd = (den - 2.0 * a2 * x) / (std::f64::consts::PI * den * den * den);
    let (gi, dgi) = smith_g1(a2, g.cos_i.min(1.0));
    let (gr, dgr) = smith_g1(a2, g.cos_r.min(1.0));
    let f = 1.0 + (1.0 / GGX_F0 - 1.0) * (1.0 - g.cos_d.clamp(0.0, 1.0)).powi(5);
    let k = f / (4.0 * g.cos_r.max(MIN_COS_R));
    let lobe = k * d * gi * gr;
    // d/dt = d/d(a^2) * 2 a^2.
    let dlobe = k * (dd * gi * gr + d * (dgi * gr + gi * dgr)) * 2.0 * a2;
    (lobe, dlobe)
}

/// GGX radiance from shading geometry: `K_s * E * lobe` ([`ggx_lobe_dt`]).
pub fn ggx_geom(ks: [f64; 3], a: f64, e: [f64; 3], g: &ShadingGeometry) -> [f64; 3] {
    let s = ggx_lobe_dt(a, g).0;
    [ks[0] * e[0] * s, ks[1] * e[1] * s, ks[2] * e[2] * s]
}

/// Specular radiance of `model` (`sigma` is its lobe parameter).
pub fn specular_geom(
    model: SpecularModel,
    ks: [f64; 3],
    sigma: f64,
    e: [f64; 3],
    g: &ShadingGeometry,
) -> [f64; 3] {
    match model {
        SpecularModel::TorranceSparrow => torrance_sparrow_geom(ks, sigma, e, g),
        SpecularModel::Ggx => ggx_geom(ks, sigma, e, g),
    }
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
        let (alpha, cos_d) = match unit(&(l + v)) {
            Some(h) => (angle_between(&n, &h), l.dot(&h)),
            None => (std::f64::consts::FRAC_PI_2, 0.0),
        };
        Some(Self {
            cos_i: n.dot(&l),
            cos_r: n.dot(&v),
            alpha,
            cos_d,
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
