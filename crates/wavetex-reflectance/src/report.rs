//! The per-run [`FitReport`].

use serde::Serialize;

use crate::specular::StopReason;

/// Median and 95th percentile of a per-texel residual.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, serde::Deserialize)]
pub struct ResidualStats {
    /// Number of texels the statistic is over.
    pub count: usize,
    /// Median of the per-texel weighted RMS residual.
    pub median: f64,
    /// 95th percentile (nearest rank).
    pub p95: f64,
}

impl ResidualStats {
    /// Statistics of `values` (non-finite values are ignored).
    pub fn of(values: &[f64]) -> Self {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return Self::default();
        }
        v.sort_by(f64::total_cmp);
        Self {
            count: v.len(),
            median: v[v.len() / 2],
            p95: v[nearest_rank(v.len(), 0.95)],
        }
    }
}

fn nearest_rank(n: usize, q: f64) -> usize {
    ((q * n as f64).ceil() as usize).clamp(1, n) - 1
}

/// Iterations and stop reasons of the Levenberg–Marquardt runs.
#[derive(Debug, Clone, PartialEq, Default, Serialize, serde::Deserialize)]
pub struct LmSummary {
    /// Texels on which LM ran (enough significant specular observations).
    pub runs: usize,
    /// Runs whose result was accepted (the peak was seen): the `Fitted` texels.
    pub accepted: usize,
    /// Median iterations.
    pub iterations_median: u32,
    /// 95th percentile of iterations.
    pub iterations_p95: u32,
    /// Maximum iterations.
    pub iterations_max: u32,
    /// How many runs stopped for each reason (reasons with zero runs omitted).
    pub stop_reasons: Vec<(StopReason, usize)>,
}

impl LmSummary {
    pub(crate) fn of(runs: &[(u32, StopReason)], accepted: usize) -> Self {
        let mut it: Vec<u32> = runs.iter().map(|r| r.0).collect();
        it.sort_unstable();
        let mut stop_reasons = Vec::new();
        for reason in [
            StopReason::ExactFit,
            StopReason::GradientSmall,
            StopReason::StepSmall,
            StopReason::CostConverged,
            StopReason::MaxIterations,
            StopReason::NoProgress,
        ] {
            let c = runs.iter().filter(|r| r.1 == reason).count();
            if c > 0 {
                stop_reasons.push((reason, c));
            }
        }
        Self {
            runs: runs.len(),
            accepted,
            iterations_median: it.get(it.len() / 2).copied().unwrap_or(0),
            iterations_p95: if it.is_empty() {
                0
            } else {
                it[nearest_rank(it.len(), 0.95)]
            },
            iterations_max: it.last().copied().unwrap_or(0),
            stop_reasons,
        }
    }
}

/// Summary of one [`crate::fit`] run.
#[derive(Debug, Clone, PartialEq, Default, Serialize, serde::Deserialize)]
pub struct FitReport {
    /// Texels in the input.
    pub n_texels: usize,
    /// Views in the input.
    pub n_views: usize,
    /// Texels with status `Fitted`.
    pub fitted: usize,
    /// Texels with status `Interpolated`.
    pub interpolated: usize,
    /// Texels with status `DiffuseOnly`.
    pub diffuse_only: usize,
    /// Texels with status `Unobserved`.
    pub unobserved: usize,
    /// Filled texels that no estimated texel reached through the graph (got the global median),
    /// summed over the specular and the diffuse fill.
    pub unreachable: usize,
    /// Specular noise level used (estimated or fixed).
    pub noise_level: f64,
    /// Significance threshold of specular observations.
    pub significance_threshold: f64,
    /// Per-texel diffuse residual (over texels with a diffuse fit).
    pub diffuse_residual: ResidualStats,
    /// Per-texel specular residual (over `Fitted` texels).
    pub specular_residual: ResidualStats,
    /// Solver statistics.
    pub lm: LmSummary,
    /// How precisely the data determine the specular parameters.
    #[serde(default)]
    pub precision: SpecularPrecision,
    /// The shared specular materials ([`crate::SpecularSharing::Materials`]; `None`: every
    /// texel kept its own fit).
    #[serde(default)]
    pub materials: Option<crate::materials::MaterialsReport>,
}

/// Medians over the fitted texels (those with finite errors) of the standard errors of the specular parameters, as the
/// parameter maps code them: `K_s` in the luma of the opponent basis (`sum / sqrt(3)`) and
/// `sigma` in radians.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, serde::Deserialize)]
pub struct SpecularPrecision {
    /// Fitted texels the medians are over.
    pub texels: usize,
    /// `K_s` luma, the noise per channel taken as `sqrt(3)` times the noise level (the level
    /// is of the channel mean).
    pub ks_se: f64,
    /// `sigma`, with the same noise.
    pub sigma_se: f64,
}

impl SpecularPrecision {
    /// From `(K_s, sigma)` per fitted texel (errors per unit noise) and the noise level.
    pub(crate) fn of(unit: &[(f64, f64)], noise: f64) -> Self {
        let med = |f: &dyn Fn(&(f64, f64)) -> f64| {
            // Finite only (a channel without light has no error to speak of), so the report
            // stays valid JSON.
            let mut v: Vec<f64> = unit.iter().map(f).filter(|x| x.is_finite()).collect();
            if v.is_empty() {
                return 0.0;
            }
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let c = 3f64.sqrt() * noise;
        Self {
            texels: unit.len(),
            ks_se: med(&|u| c * u.0),
            sigma_se: med(&|u| c * u.1),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn precision_is_finite_and_serializes_whatever_the_fits_gave() {
        let unit = [
            (1.0, 2.0),
            (f64::INFINITY, 3.0),
            (f64::NAN, f64::INFINITY),
            (3.0, 4.0),
        ];
        let p = SpecularPrecision::of(&unit, 0.01);
        let c = 3f64.sqrt() * 0.01;
        assert_eq!(p.texels, 4);
        assert!((p.ks_se - 3.0 * c).abs() < 1e-12, "{p:?}");
        assert!((p.sigma_se - 3.0 * c).abs() < 1e-12, "{p:?}");
        let none = SpecularPrecision::of(&[(f64::INFINITY, f64::NAN)], 0.01);
        assert_eq!((none.ks_se, none.sigma_se), (0.0, 0.0));
        let json = serde_json::to_string(&p).expect("json");
        let back: SpecularPrecision = serde_json::from_str(&json).expect("back");
        assert_eq!(back, p);
    }
}
