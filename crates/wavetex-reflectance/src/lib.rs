//! Reflectance fitting for wavetex: per-texel Lambertian and Torrance–Sparrow parameters from
//! the separated diffuse/specular patch sequences (Sato, Wheeler & Ikeuchi 1997, as used by the
//! Wavelet-Texture method), interpolation where no highlight was seen, and model rendering in
//! patch space.
//!
//! # Models
//!
//! - Diffuse (Lambertian): `I_d = K_d * E * cos(theta_i)`, `K_d` per channel.
//! - Specular (simplified Torrance–Sparrow):
//!   `I_s = K_s * E * exp(-alpha^2 / (2 sigma^2)) / cos(theta_r)`, `K_s` per channel, one `sigma`.
//!
//! `theta_i`: angle between normal and light; `theta_r`: between normal and view; `alpha`:
//! between normal and the half vector of light and view; `E` = intensity / d^2 for a point light,
//! the intensity for a directional one. The implied BRDFs (`K_d` and
//! `K_s exp(..) / (cos theta_i cos theta_r)`) are reciprocal in light and view.
//! Pure functions: [`lambert`], [`torrance_sparrow`], [`specular_lobe`], [`ShadingGeometry`].
//!
//! # Data flow
//!
//! [`FitInput`] (texel positions/normals, per-view [`ViewCondition`], diffuse/specular/weight/lit
//! arrays in the layout `[view * n_texels + texel]`, a CSR [`TexelGraph`] of surface neighbours)
//! + [`FitParams`] → [`fit`]:
//!
//! 1. noise level of the specular component (MAD far from the mirror direction, [`estimate_noise`]);
//! 2. per texel, in parallel (rayon, order preserving, so deterministic): gather the usable
//!    observations (valid, lit, not in cast shadow, not grazing), fit `K_d` by weighted linear
//!    least squares (weights `cos theta_r`), then — when enough observations have significant
//!    specular — `K_s`, `sigma` by variable-projection Levenberg–Marquardt ([`specular`]); the
//!    fit is kept only if an observation lay near the mirror direction;
//! 3. by default ([`SpecularSharing::Materials`]) the fitted texels then share a few specular
//!    materials, lobes fitted to all the observations of their texels, as many as a
//!    cross-validation between the two halves of the views keeps ([`materials`]);
//! 4. the remaining texels get `K_s`, `sigma` (and `K_d` where unobserved) by ring-wise
//!    inverse-distance interpolation over the graph ([`interpolate`]);
//!
//! → [`Parameters`] (`kd`, `ks`, `sigma`, [`TexelStatus`]) and a [`FitReport`].
//! [`estimate_normals`] ([`normals`]) refines the per-texel normals jointly with `K_d` by
//! photometric stereo, for the fit to use instead of the mesh normals; [`holdout_errors`]
//! ([`holdout`]) checks on views it was not fitted to whether the estimate predicts them better.
//! [`shade_texels`] predicts diffuse and specular per texel for any view; [`model_rmse`] and
//! [`rmse`] compare predictions with observations.

mod diffuse;
mod driver;
pub mod highlights;
pub mod holdout;
pub mod input;
pub mod interpolate;
pub mod materials;
pub mod model;
pub mod normals;
mod observe;
pub mod params;
pub mod render;
pub mod report;
pub mod specular;

pub use driver::{estimate_noise, fit};
pub use highlights::{refine_from_highlights, HighlightParams, HighlightReport};
pub use holdout::{holdout_errors, HoldoutErrors};
pub use input::{FitError, FitInput, TexelGraph, ViewCondition};
pub use materials::{Material, MaterialsReport, SpecularSharing};
pub use model::{
    ggx_geom, ggx_lobe_dt, irradiance, lambert, specular_geom, specular_lobe, torrance_sparrow,
    torrance_sparrow_geom, unit, ShadingGeometry, SpecularModel, GGX_F0, MIN_COS_R,
};
pub use normals::{
    estimate_normals, fresnel_transmission, Layout, NormalEstimate, NormalInput, NormalParams,
    NormalReport, NormalStatus, NormalStop,
};
pub use params::{FitParams, LmParams, NoiseLevel, Parameters, TexelStatus};
pub use render::{model_rmse, rmse, shade_texels, ModelRmse};
pub use report::{FitReport, LmSummary, ResidualStats, SpecularPrecision};
pub use specular::{StopReason, UnitErrors};
