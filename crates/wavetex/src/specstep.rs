//! The specular maps' quantizer steps, no finer than the photographs determine them (issue #11).
//!
//! The steps of the parameter maps are tied to `keep` ([`ParamSteps::for_keep`]). How precisely
//! the fitted `K_s` and `sigma` are known, though, depends on the capture: where the photographs
//! are noisy, a texel's specular fit follows the noise (a highlight is seen in one to three
//! views), and coding its digits below the noise costs bytes that predict nothing. The fit
//! reports the standard error of every texel's `K_s` and `sigma`
//! ([`wavetex_reflectance::SpecularPrecision`]: the weighted least-squares errors at the noise
//! level it estimated, median over the fitted texels). [`specular_factor`] makes the `K_s` step
//! at least `sqrt(12)` times the `K_s` standard error, where a uniform quantizer's error
//! (`step / sqrt(12)`) equals the estimate's own, and scales the `sigma` step by the same
//! factor (a lobe's width matters in proportion to its strength).
//!
//! On captures without noise the standard error is far below the steps tied to `keep` and
//! nothing changes (docs/RESULTS.md has the figures per capture).
//!
//! Data flow: [`wavetex_reflectance::FitReport::precision`] and the steps tied to `keep` ->
//! [`specular_factor`] -> [`SpecularStepChoice`] -> [`ParamSteps::with_specular_factor`] -> the
//! PARM section.

use serde::{Deserialize, Serialize};
use wavetex_reflectance::SpecularPrecision;

use crate::sections::ParamSteps;

/// How the steps of the specular maps are set (`--specular-step`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub enum SpecularStep {
    /// No finer than the fit's precision ([`specular_factor`]).
    #[default]
    Auto,
    /// The steps tied to `keep` times this factor.
    Factor(f32),
}

/// The multiple of the `K_s` standard error below which [`specular_factor`] keeps no step:
/// `sqrt(12)`, where the quantizer's error equals the estimate's.
pub const SE_MULTIPLE: f64 = 3.464_101_615_137_754_6;

/// The largest factor [`specular_factor`] gives (the maps then hold little but their means).
pub const MAX_FACTOR: f32 = 64.0;

/// What [`specular_factor`] decided from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SpecularStepChoice {
    /// Median standard error of the fitted texels' `K_s` luma.
    pub ks_se: f64,
    /// The `K_s` step tied to `keep`.
    pub keep_step: f32,
    /// The factor taken (at least 1).
    pub factor: f32,
}

impl ParamSteps {
    /// These steps with the `K_s` and `sigma` steps times `factor`.
    pub fn with_specular_factor(self, factor: f32) -> Self {
        Self {
            ks: self.ks * factor,
            sigma: self.sigma * factor,
            ..self
        }
    }
}

/// The factor of the specular steps over `steps` that makes the `K_s` step at least
/// [`SE_MULTIPLE`] times the fit's `K_s` standard error (1 when it already is, or when no texel
/// was fitted; at most [`MAX_FACTOR`]).
///
/// ```
/// use wavetex::sections::ParamSteps;
/// use wavetex::specstep::specular_factor;
/// use wavetex_reflectance::SpecularPrecision;
///
/// let steps = ParamSteps::for_keep(2.0); // K_s step 0.01
/// let clean = SpecularPrecision { texels: 100, ks_se: 0.0005, sigma_se: 0.001 };
/// assert_eq!(specular_factor(&clean, &steps).factor, 1.0);
/// let noisy = SpecularPrecision { texels: 100, ks_se: 0.01, sigma_se: 0.02 };
/// let f = specular_factor(&noisy, &steps).factor;
/// assert!((f - 3.464).abs() < 1e-3, "{f}");
/// ```
pub fn specular_factor(precision: &SpecularPrecision, steps: &ParamSteps) -> SpecularStepChoice {
    let floor = SE_MULTIPLE * precision.ks_se;
    let keep_step = steps.ks;
    let factor = if precision.texels > 0 && floor.is_finite() && keep_step > 0.0 {
        ((floor / f64::from(keep_step)) as f32).clamp(1.0, MAX_FACTOR)
    } else {
        1.0
    };
    SpecularStepChoice {
        ks_se: precision.ks_se,
        keep_step,
        factor,
    }
}
