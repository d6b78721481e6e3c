//! Fit settings ([`FitParams`]) and the fitted per-texel [`Parameters`].

use nalgebra::Vector3;

use crate::materials::SpecularSharing;
use crate::model::SpecularModel;
use serde::Serialize;

/// How the specular noise level is obtained.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum NoiseLevel {
    /// Estimated from the data: 1.4826 x MAD of the specular channel mean of observations far
    /// from the mirror direction (`alpha > FitParams::noise_far_alpha`). For independent
    /// per-channel noise of standard deviation `s` this is `s / sqrt(3)`.
    Auto,
    /// A fixed standard deviation of the specular channel mean (linear radiance).
    Fixed(f64),
}

/// Settings of the Levenberg–Marquardt solver for `sigma` (see [`crate::specular`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LmParams {
    /// Maximum number of iterations (evaluated steps).
    pub max_iterations: u32,
    /// Stop when the step in `ln(sigma)` is below this.
    pub x_tol: f64,
    /// Stop when the relative cost decrease of an accepted step is below this.
    pub f_tol: f64,
    /// Stop when `|gradient| <= g_tol * (cost + tiny)`.
    pub g_tol: f64,
    /// Initial damping.
    pub lambda0: f64,
}

impl Default for LmParams {
    fn default() -> Self {
        Self {
            max_iterations: 50,
            x_tol: 1e-9,
            f_tol: 1e-12,
            g_tol: 1e-10,
            lambda0: 1e-3,
        }
    }
}

/// Thresholds and settings of [`crate::fit`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FitParams {
    /// Observations with `cos(theta_i)` at or below this count as unlit.
    pub min_cos_i: f64,
    /// Observations with `cos(theta_r)` at or below this are too grazing for the diffuse fit.
    pub min_cos_r: f64,
    /// Same for the specular fit (the `1 / cos(theta_r)` factor amplifies noise).
    pub min_cos_r_specular: f64,
    /// Minimum usable observations for a diffuse fit.
    pub min_diffuse_obs: usize,
    /// Minimum significant specular observations (above the noise threshold) for a fit.
    pub min_specular_obs: usize,
    /// Specular fit uses observations with `alpha` below this (radians).
    pub max_alpha: f64,
    /// Noise level of the specular component.
    pub noise: NoiseLevel,
    /// Observations with `alpha` above this are "far from the mirror direction" (noise estimate).
    pub noise_far_alpha: f64,
    /// Significant specular = luminance above `noise_k * noise`.
    pub noise_k: f64,
    /// Absolute floor of the significance threshold (linear radiance).
    pub min_significant: f64,
    /// A fit is accepted only when the observation closest to the mirror direction has
    /// `alpha <= max_peak_offset * sigma` (the peak was seen); otherwise the texel is interpolated.
    pub max_peak_offset: f64,
    /// Lower bound of `sigma` (radians).
    pub sigma_min: f64,
    /// Upper bound of `sigma` (radians).
    pub sigma_max: f64,
    /// `sigma` given to texels when no texel at all could be fitted.
    pub default_sigma: f64,
    /// Solver settings.
    pub lm: LmParams,
    /// The specular lobe to fit.
    pub specular: SpecularModel,
    /// Whether fitted texels keep their own `K_s`, `sigma` or share a few materials.
    pub specular_sharing: SpecularSharing,
}

impl Default for FitParams {
    fn default() -> Self {
        Self {
            min_cos_i: 0.1,
            min_cos_r: 0.1,
            min_cos_r_specular: 0.2,
            min_diffuse_obs: 2,
            min_specular_obs: 3,
            max_alpha: 1.0,
            noise: NoiseLevel::Auto,
            noise_far_alpha: 0.8,
            noise_k: 3.0,
            min_significant: 1e-4,
            max_peak_offset: 2.0,
            sigma_min: 0.01,
            sigma_max: 1.0,
            default_sigma: 0.2,
            lm: LmParams::default(),
            specular: SpecularModel::default(),
            specular_sharing: SpecularSharing::default(),
        }
    }
}

/// How a texel got its parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum TexelStatus {
    /// `K_d` and `K_s`, `sigma` fitted from its own observations.
    Fitted,
    /// `K_d` fitted; `K_s`, `sigma` interpolated from fitted texels nearby on the surface.
    Interpolated,
    /// `K_d` fitted; no specular fit anywhere to interpolate from (`K_s = 0`).
    DiffuseOnly,
    /// Too few usable observations even for `K_d`; all parameters interpolated (or defaults).
    Unobserved,
}

/// Reflection-model parameters of every texel. All values are finite; `K_d`, `K_s` >= 0 and
/// `sigma` within `[sigma_min, sigma_max]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Parameters {
    /// Lambertian albedo per channel.
    pub kd: Vec<[f32; 3]>,
    /// Specular coefficient per channel.
    pub ks: Vec<[f32; 3]>,
    /// Specular lobe width (radians).
    pub sigma: Vec<f32>,
    /// Provenance of each texel's parameters.
    pub status: Vec<TexelStatus>,
    /// Shading normal per texel (unit), estimated from the photographs; empty: the mesh's
    /// interpolated normals ([`Parameters::shading_normals`]).
    #[serde(skip)]
    pub normals: Vec<Vector3<f64>>,
    /// The specular lobe `ks` and `sigma` belong to.
    pub lobe: SpecularModel,
}

impl Parameters {
    /// The normals to shade with: [`Parameters::normals`] when it has one per texel of `mesh`,
    /// else `mesh` (the mesh's interpolated normals).
    pub fn shading_normals<'a>(&'a self, mesh: &'a [Vector3<f64>]) -> &'a [Vector3<f64>] {
        if !self.normals.is_empty() && self.normals.len() == mesh.len() {
            &self.normals
        } else {
            mesh
        }
    }
}
