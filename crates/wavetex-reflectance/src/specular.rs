//! Specular fit: `I_s = K_s * E * exp(-alpha^2 / (2 sigma^2)) / cos(theta_r)` per texel, by
//! variable projection: for a given `sigma` the model is linear in each `K_s,c`, so `K_s` is
//! solved in closed form (clamped >= 0) and Levenberg–Marquardt runs on the single remaining
//! unknown `t = ln(sigma)` with the exact Jacobian of the projected residual.
//!
//! Why our own solver rather than the `levenberg-marquardt` crate on 4 unknowns: the projected
//! problem has one unknown, so every LM step is a scalar division over ~36 observations with no
//! allocation and no matrix factorisation, and it cannot wander into a poor `(K_s, sigma)`
//! combination (the `K_s` are always optimal for the current `sigma`). Also, the
//! `levenberg-marquardt` crate 0.15 depends on nalgebra 0.34 while the workspace uses 0.33, so it
//! would pull in a second nalgebra. Measured cost of one texel solve: see `benches/fit.rs`
//! (`fit_specular_one_texel_36obs`) and the crate report. The start is the best of a
//! data-driven estimate (peak and width of the observed lobe) and a coarse log-spaced grid over
//! `[sigma_min, sigma_max]`, which makes the 1-D problem safe against local minima.

use serde::Serialize;

use crate::model::{ggx_lobe_dt, ShadingGeometry, SpecularModel};
use crate::observe::{lum, Obs};
use crate::params::{FitParams, LmParams};

/// Why a Levenberg–Marquardt run stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, serde::Deserialize)]
pub enum StopReason {
    /// The residual is zero to rounding.
    ExactFit,
    /// The gradient is negligible relative to residual and Jacobian norms.
    GradientSmall,
    /// The step in `ln(sigma)` fell below `x_tol` (also when pinned at a bound).
    StepSmall,
    /// The relative cost decrease fell below `f_tol`.
    CostConverged,
    /// `max_iterations` reached.
    MaxIterations,
    /// Damping grew without finding a decrease.
    NoProgress,
}

/// One specular observation prepared for the solver.
#[derive(Debug, Clone, Copy)]
pub struct SpecObs {
    /// `alpha^2` (radians^2).
    pub alpha2: f64,
    /// `1 / cos(theta_r)` (the caller excludes grazing views).
    pub inv_cr: f64,
    /// Irradiance per channel.
    pub e: [f64; 3],
    /// Observed specular radiance per channel.
    pub s: [f64; 3],
    /// Weight (> 0).
    pub w: f64,
    /// The full shading geometry (the GGX lobe needs all of it).
    pub geo: ShadingGeometry,
}

impl SpecObs {
    pub(crate) fn from_obs(o: &Obs) -> Self {
        Self {
            alpha2: o.g.alpha * o.g.alpha,
            inv_cr: 1.0 / o.g.cos_r,
            e: o.e,
            s: o.s,
            w: o.w,
            geo: o.g,
        }
    }

    /// The lobe of `model` at `t = ln(sigma)` and its derivative with respect to `t`.
    fn lobe(&self, model: SpecularModel, t: f64) -> (f64, f64) {
        match model {
            SpecularModel::TorranceSparrow => {
                let inv_s2 = (-2.0 * t).exp();
                let g = (-self.alpha2 * 0.5 * inv_s2).exp() * self.inv_cr;
                (g, g * self.alpha2 * inv_s2)
            }
            SpecularModel::Ggx => ggx_lobe_dt(t.exp(), &self.geo),
        }
    }
}

/// Result of a texel's specular fit.
#[derive(Debug, Clone, Copy)]
pub struct SpecularFit {
    /// `K_s` per channel (>= 0).
    pub ks: [f64; 3],
    /// Lobe width (radians).
    pub sigma: f64,
    /// Weighted RMS residual (mean over channels) at the solution.
    pub rms: f64,
    /// LM iterations (evaluated steps).
    pub iterations: u32,
    /// Why LM stopped.
    pub stop: StopReason,
    /// Standard errors of the solution per unit of observation noise (multiply by the noise's
    /// standard deviation in radiance, per channel): `ln(sigma)` and `K_s` per channel, from the
    /// sandwich form `sqrt(sum w^2 j^2) / sum w j^2` of weighted least squares, `j` the
    /// derivative of the model at an observation (for `K_s`, with `sigma` held). Infinite where
    /// the data do not determine the value (no lobe seen).
    pub unit_se: UnitErrors,
}

/// Standard errors of a specular fit per unit of observation noise ([`SpecularFit::unit_se`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnitErrors {
    /// Of `ln(sigma)`.
    pub ln_sigma: f64,
    /// Of `K_s` per channel.
    pub ks: [f64; 3],
}

/// [`UnitErrors`] of the projected problem at `t = ln(sigma)` with the `K_s` of `ev`: for
/// `ln(sigma)` the projected Jacobian (the `K_s` re-solved with it, as the LM sees it, so the
/// error is the marginal one), for `K_s` the linear one with `sigma` held.
fn unit_errors(obs: &[SpecObs], t: f64, ev: &Eval, model: SpecularModel) -> UnitErrors {
    let (mut saa, mut sw2aa) = ([0.0f64; 3], [0.0f64; 3]);
    let (mut saa1, mut sa1s) = ([0.0f64; 3], [0.0f64; 3]);
    for o in obs {
        let (g, g1) = o.lobe(model, t);
        for c in 0..3 {
            let a = o.e[c] * g;
            saa[c] += o.w * a * a;
            sw2aa[c] += o.w * o.w * a * a;
            saa1[c] += o.w * a * o.e[c] * g1;
            sa1s[c] += o.w * o.e[c] * g1 * o.s[c];
        }
    }
    let k1: [f64; 3] = std::array::from_fn(|c| {
        if saa[c] > 1e-300 && ev.ks[c] > 0.0 {
            (sa1s[c] - 2.0 * ev.ks[c] * saa1[c]) / saa[c]
        } else {
            0.0
        }
    });
    let (mut sjj, mut sw2jj) = (0.0f64, 0.0f64);
    for o in obs {
        let (g, g1) = o.lobe(model, t);
        for (c, k1c) in k1.iter().enumerate() {
            let j = ev.ks[c] * o.e[c] * g1 + k1c * o.e[c] * g;
            sjj += o.w * j * j;
            sw2jj += o.w * o.w * j * j;
        }
    }
    let se = |num: f64, den: f64| {
        if den > 1e-300 && num.is_finite() {
            num.sqrt() / den
        } else {
            f64::INFINITY
        }
    };
    UnitErrors {
        ln_sigma: se(sw2jj, sjj),
        ks: std::array::from_fn(|c| se(sw2aa[c], saa[c])),
    }
}

#[derive(Debug, Clone, Copy)]
struct Eval {
    cost: f64,
    grad: f64,
    hess: f64,
    ks: [f64; 3],
}

/// Cost, gradient and Gauss–Newton Hessian of the projected problem at `t = ln(sigma)`.
fn evaluate(obs: &[SpecObs], t: f64, model: SpecularModel) -> Eval {
    // Sums per channel: <a,a>, <a,s>, <a,a'>, <a',s> (a = E g, a' = da/dt).
    let mut saa = [0.0f64; 3];
    let mut sas = [0.0f64; 3];
    let mut saa1 = [0.0f64; 3];
    let mut sa1s = [0.0f64; 3];
    for o in obs {
        let (g, g1) = o.lobe(model, t);
        for c in 0..3 {
            let a = o.e[c] * g;
            let a1 = o.e[c] * g1;
            saa[c] += o.w * a * a;
            sas[c] += o.w * a * o.s[c];
            saa1[c] += o.w * a * a1;
            sa1s[c] += o.w * a1 * o.s[c];
        }
    }
    let mut k = [0.0f64; 3];
    let mut k1 = [0.0f64; 3];
    for c in 0..3 {
        if saa[c] > 1e-300 && sas[c] > 0.0 {
            k[c] = sas[c] / saa[c];
            k1[c] = (sa1s[c] - 2.0 * k[c] * saa1[c]) / saa[c];
        }
    }
    let (mut cost, mut grad, mut hess) = (0.0, 0.0, 0.0);
    for o in obs {
        let (g, g1) = o.lobe(model, t);
        for c in 0..3 {
            let a = o.e[c] * g;
            let a1 = o.e[c] * g1;
            let r = o.s[c] - k[c] * a;
            let j = -(k[c] * a1 + k1[c] * a);
            cost += o.w * r * r;
            grad += o.w * r * j;
            hess += o.w * j * j;
        }
    }
    Eval {
        cost,
        grad,
        hess,
        ks: k,
    }
}

/// Initial `sigma` from the data: the normalised lobe `y = lum(s) cos(theta_r) / lum(E)` peaks at
/// the observation nearest the mirror direction; each other significant observation gives a
/// width estimate `sigma^2 = (alpha^2 - alpha_p^2) / (2 ln(y_p / y))`; take their median.
fn initial_sigma(obs: &[SpecObs], threshold: f64, p: &FitParams) -> f64 {
    let y = |o: &SpecObs| {
        let le = lum(&o.e);
        if le > 0.0 {
            lum(&o.s) / (le * o.inv_cr)
        } else {
            0.0
        }
    };
    let sig: Vec<&SpecObs> = obs.iter().filter(|o| lum(&o.s) > threshold).collect();
    let Some(peak) = sig.iter().copied().max_by(|a, b| y(a).total_cmp(&y(b))) else {
        return p.default_sigma;
    };
    let yp = y(peak);
    let mut est: Vec<f64> = sig
        .iter()
        .filter_map(|o| {
            let yo = y(o);
            let da = o.alpha2 - peak.alpha2;
            (yo > 0.0 && yo < yp && da > 0.0).then(|| (da / (2.0 * (yp / yo).ln())).sqrt())
        })
        .filter(|s| s.is_finite())
        .collect();
    if est.is_empty() {
        return p.default_sigma;
    }
    est.sort_by(f64::total_cmp);
    est[est.len() / 2].clamp(p.sigma_min, p.sigma_max)
}

/// Number of grid points of the start search.
const GRID: usize = 8;

/// `ln` of `p.sigma_min`, `p.sigma_max` made safe (positive, ordered).
fn t_bounds(p: &FitParams) -> (f64, f64) {
    let lo = if p.sigma_min.is_finite() {
        p.sigma_min.max(1e-6)
    } else {
        1e-6
    };
    let hi = if p.sigma_max.is_finite() {
        p.sigma_max.max(lo)
    } else {
        lo.max(1.0)
    };
    (lo.ln(), hi.ln())
}

/// Fits `K_s` (RGB) and `sigma` to one texel's observations `obs`; `threshold` is the
/// significance threshold (channel-mean radiance) used for the initial guess. Uses
/// `p.sigma_min`, `p.sigma_max`, `p.default_sigma` (must be positive) and `p.lm`.
pub fn fit_specular(obs: &[SpecObs], threshold: f64, p: &FitParams) -> SpecularFit {
    let (tmin, tmax) = t_bounds(p);
    let model = p.specular;
    // The data-driven start reads the Gaussian width of the Torrance–Sparrow lobe; the GGX fit
    // starts from the default and the grid.
    let start = match model {
        SpecularModel::TorranceSparrow => initial_sigma(obs, threshold, p),
        SpecularModel::Ggx => p.default_sigma,
    };
    let mut t = start.ln().clamp(tmin, tmax);
    let mut ev = evaluate(obs, t, model);
    for i in 0..GRID {
        let tg = tmin + (tmax - tmin) * (i as f64 + 0.5) / GRID as f64;
        let eg = evaluate(obs, tg, model);
        if eg.cost < ev.cost {
            t = tg;
            ev = eg;
        }
    }
    finish(obs, t, ev, tmin, tmax, p)
}

fn finish(obs: &[SpecObs], t: f64, ev: Eval, tmin: f64, tmax: f64, p: &FitParams) -> SpecularFit {
    let model = p.specular;
    let (t, ev, iterations, stop) = lm_1d(obs, t, ev, tmin, tmax, &p.lm, model);
    let sw: f64 = obs.iter().map(|o| 3.0 * o.w).sum();
    let rms = (ev.cost.max(0.0) / sw).sqrt();
    SpecularFit {
        ks: ev.ks,
        sigma: t.exp(),
        rms: if rms.is_finite() { rms } else { 0.0 },
        iterations,
        stop,
        unit_se: unit_errors(obs, t, &ev, model),
    }
}

/// The least-squares `K_s` (per channel, >= 0) of the lobe of width `sigma` on `obs`.
pub(crate) fn ks_for(obs: &[SpecObs], sigma: f64, model: SpecularModel) -> [f64; 3] {
    evaluate(obs, sigma.ln(), model).ks
}

/// Weighted squared error `sum w |s - K_s E lobe|^2` of the lobe `(ks, sigma)` of `model` on
/// `obs` (how well a fit predicts observations it was not fitted to).
pub(crate) fn cost_at(obs: &[SpecObs], ks: &[f64; 3], sigma: f64, model: SpecularModel) -> f64 {
    let t = sigma.ln();
    obs.iter()
        .map(|o| {
            let (g, _) = o.lobe(model, t);
            (0..3)
                .map(|c| {
                    let r = o.s[c] - ks[c] * o.e[c] * g;
                    o.w * r * r
                })
                .sum::<f64>()
        })
        .sum()
}

/// Levenberg–Marquardt on the scalar `t` within `[tmin, tmax]`.
fn lm_1d(
    obs: &[SpecObs],
    mut t: f64,
    mut ev: Eval,
    tmin: f64,
    tmax: f64,
    lm: &LmParams,
    model: SpecularModel,
) -> (f64, Eval, u32, StopReason) {
    let sss: f64 = obs
        .iter()
        .map(|o| o.w * (o.s[0] * o.s[0] + o.s[1] * o.s[1] + o.s[2] * o.s[2]))
        .sum();
    let mut lambda = lm.lambda0;
    for it in 0..lm.max_iterations {
        if ev.cost <= 1e-28 * sss {
            return (t, ev, it, StopReason::ExactFit);
        }
        if ev.hess <= 0.0 || ev.grad.abs() <= lm.g_tol * (ev.hess * ev.cost).sqrt() {
            return (t, ev, it, StopReason::GradientSmall);
        }
        let step = -ev.grad / (ev.hess * (1.0 + lambda));
        let tn = (t + step).clamp(tmin, tmax);
        if (tn - t).abs() < lm.x_tol || !tn.is_finite() {
            return (t, ev, it + 1, StopReason::StepSmall);
        }
        let en = evaluate(obs, tn, model);
        if en.cost < ev.cost {
            let rel = (ev.cost - en.cost) / ev.cost;
            t = tn;
            ev = en;
            lambda = (lambda * 0.1).max(1e-12);
            if rel < lm.f_tol {
                return (t, ev, it + 1, StopReason::CostConverged);
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e12 {
                return (t, ev, it + 1, StopReason::NoProgress);
            }
        }
    }
    (t, ev, lm.max_iterations, StopReason::MaxIterations)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn synth(ks: [f64; 3], sigma: f64) -> Vec<SpecObs> {
        (0..30)
            .map(|i| {
                let alpha = 0.02 + 0.03 * i as f64;
                let inv_cr = 1.0 / (0.5 + 0.01 * i as f64);
                let e = [2.0, 2.1, 1.9];
                let g = (-alpha * alpha / (2.0 * sigma * sigma)).exp() * inv_cr;
                SpecObs {
                    alpha2: alpha * alpha,
                    inv_cr,
                    e,
                    s: [ks[0] * e[0] * g, ks[1] * e[1] * g, ks[2] * e[2] * g],
                    w: 1.0,
                    geo: ShadingGeometry {
                        cos_i: 0.8,
                        cos_r: 1.0 / inv_cr,
                        alpha,
                        cos_d: 0.9,
                    },
                }
            })
            .collect()
    }

    #[test]
    fn recovers_exact_lobe() {
        let p = FitParams::default();
        for &(sigma, ks) in &[
            (0.05, [0.3, 0.2, 0.1]),
            (0.15, [0.5, 0.5, 0.5]),
            (0.4, [0.1, 0.2, 0.3]),
        ] {
            let f = fit_specular(&synth(ks, sigma), 1e-6, &p);
            assert!(
                (f.sigma - sigma).abs() <= 1e-6 + 1e-6 * sigma,
                "{f:?} vs {sigma}"
            );
            for (got, want) in f.ks.iter().zip(ks) {
                assert!((got - want).abs() <= 1e-6 + 1e-6 * want, "{f:?}");
            }
        }
    }

    /// The reported standard errors are those of the estimates: over 400 seeded trials of a
    /// lobe observed with Gaussian noise, the spread of the fitted `ln(sigma)` and `K_s` is the
    /// unit error times the noise, within 15% (the sampling error of a spread over 400 trials
    /// is about 3.5%; the rest is the linearization of a nonlinear fit).
    #[test]
    fn standard_errors_match_the_spread_of_noisy_fits() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let p = FitParams::default();
        let (ks, sigma, noise) = ([0.3, 0.2, 0.1], 0.12, 0.01);
        let clean = synth(ks, sigma);
        let exact = fit_specular(&clean, 1e-6, &p);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let normal = Normal::new(0.0, noise).expect("normal");
        let (mut t, mut k0) = (Vec::new(), Vec::new());
        for _ in 0..400 {
            let obs: Vec<SpecObs> = clean
                .iter()
                .map(|o| {
                    let mut o = *o;
                    for c in 0..3 {
                        o.s[c] += normal.sample(&mut rng);
                    }
                    o
                })
                .collect();
            let f = fit_specular(&obs, 1e-6, &p);
            t.push(f.sigma.ln());
            k0.push(f.ks[0]);
        }
        let spread = |v: &[f64]| {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
        };
        let (st, sk) = (spread(&t), spread(&k0));
        let (pt, pk) = (noise * exact.unit_se.ln_sigma, noise * exact.unit_se.ks[0]);
        eprintln!("ln sigma {st} vs {pt}, K_s {sk} vs {pk}");
        assert!(
            (st / pt - 1.0).abs() < 0.15,
            "ln sigma: spread {st}, reported {pt}"
        );
        // `K_s`'s error is reported with `sigma` held, a lower bound of its marginal spread.
        assert!(
            sk >= 0.9 * pk && sk < 1.5 * pk,
            "K_s: spread {sk}, reported {pk}"
        );
    }

    #[test]
    fn gradient_matches_finite_difference() {
        let mut obs = synth([0.3, 0.2, 0.1], 0.12);
        for (i, o) in obs.iter_mut().enumerate() {
            o.s[0] += 0.01 * ((i * 7 % 5) as f64 - 2.0);
        }
        let t = 0.2f64.ln();
        let h = 1e-6;
        for model in [SpecularModel::TorranceSparrow, SpecularModel::Ggx] {
            let ev = |t: f64| evaluate(&obs, t, model);
            let fd = (ev(t + h).cost - ev(t - h).cost) / (2.0 * h);
            let g = 2.0 * ev(t).grad;
            assert!(
                (fd - g).abs() <= 1e-6 + 1e-4 * g.abs(),
                "{model:?}: fd {fd} analytic {g}"
            );
        }
    }

    /// Observations of an exact GGX lobe over a spread of geometries.
    fn synth_ggx(ks: [f64; 3], a: f64) -> Vec<SpecObs> {
        (0..40)
            .map(|i| {
                let alpha = 0.01 + 0.02 * i as f64;
                let geo = ShadingGeometry {
                    cos_i: 0.9 - 0.01 * i as f64,
                    cos_r: 0.85 - 0.008 * i as f64,
                    alpha,
                    cos_d: 0.95 - 0.01 * i as f64,
                };
                let e = [2.0, 2.1, 1.9];
                let g = ggx_lobe_dt(a, &geo).0;
                SpecObs {
                    alpha2: alpha * alpha,
                    inv_cr: 1.0 / geo.cos_r,
                    e,
                    s: [ks[0] * e[0] * g, ks[1] * e[1] * g, ks[2] * e[2] * g],
                    w: 1.0,
                    geo,
                }
            })
            .collect()
    }

    #[test]
    fn recovers_exact_ggx_lobe() {
        let p = FitParams {
            specular: SpecularModel::Ggx,
            ..FitParams::default()
        };
        for &(a, ks) in &[
            (0.05, [0.3, 0.2, 0.1]),
            (0.12, [1.0, 1.0, 1.0]),
            (0.4, [0.5, 0.6, 0.7]),
        ] {
            let f = fit_specular(&synth_ggx(ks, a), 1e-6, &p);
            assert!((f.sigma - a).abs() <= 1e-6 + 1e-5 * a, "{f:?} vs {a}");
            for (got, want) in f.ks.iter().zip(ks) {
                assert!((got - want).abs() <= 1e-6 + 1e-5 * want, "{f:?}");
            }
        }
    }
}
