//! The per-run driver: noise estimate, per-texel diffuse then specular fits (rayon, order
//! preserving), interpolation over the surface graph, and the report.

use rayon::prelude::*;

use crate::diffuse::{fit_diffuse, DiffuseFit};
use crate::input::{FitError, FitInput};
use crate::interpolate::fill;
use crate::materials::{share_materials, SpecularSharing};
use crate::observe::{gather, lum, specular_usable, Obs};
use crate::params::{FitParams, NoiseLevel, Parameters, TexelStatus};
use crate::report::{FitReport, LmSummary, ResidualStats, SpecularPrecision};
use crate::specular::{fit_specular, SpecObs, SpecularFit, StopReason};

/// Outcome of one texel before interpolation.
struct TexelOutcome {
    diffuse: Option<DiffuseFit>,
    /// LM ran: its result and whether it was accepted (peak seen).
    specular: Option<(SpecularFit, bool)>,
}

/// Estimates the specular noise level: 1.4826 x MAD of the specular luminance of the usable
/// observations with `alpha > noise_far_alpha`. Returns 0 when there are none.
pub fn estimate_noise(input: &FitInput, params: &FitParams) -> Result<f64, FitError> {
    input.validate()?;
    Ok(estimate_noise_unchecked(input, params))
}

fn estimate_noise_unchecked(input: &FitInput, params: &FitParams) -> f64 {
    let per_texel: Vec<Vec<f64>> = (0..input.n_texels())
        .into_par_iter()
        .map_init(Vec::new, |buf: &mut Vec<Obs>, t| {
            gather(input, t, params, buf);
            buf.iter()
                .filter(|o| o.g.alpha > params.noise_far_alpha)
                .map(|o| lum(&o.s))
                .collect()
        })
        .collect();
    let mut v: Vec<f64> = per_texel.into_iter().flatten().collect();
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let med = v[v.len() / 2];
    let mut dev: Vec<f64> = v.iter().map(|x| (x - med).abs()).collect();
    dev.sort_by(f64::total_cmp);
    1.4826 * dev[dev.len() / 2]
}

fn fit_texel(
    input: &FitInput,
    t: usize,
    p: &FitParams,
    threshold: f64,
    buf: &mut (Vec<Obs>, Vec<SpecObs>),
) -> TexelOutcome {
    let (obs, spec) = buf;
    gather(input, t, p, obs);
    let diffuse = fit_diffuse(obs, p);
    spec.clear();
    let mut n_sig = 0usize;
    let mut min_alpha_sig = f64::INFINITY;
    for o in obs.iter() {
        if specular_usable(o, p) {
            spec.push(SpecObs::from_obs(o));
            if lum(&o.s) > threshold {
                n_sig += 1;
                min_alpha_sig = min_alpha_sig.min(o.g.alpha);
            }
        }
    }
    let specular = (diffuse.is_some() && n_sig >= p.min_specular_obs.max(1)).then(|| {
        let f = fit_specular(spec, threshold, p);
        let ok = f.ks.iter().all(|k| k.is_finite())
            && lum(&f.ks) > 0.0
            && f.sigma.is_finite()
            && min_alpha_sig <= p.max_peak_offset * f.sigma;
        (f, ok)
    });
    TexelOutcome { diffuse, specular }
}

fn finite_or(x: f64, fallback: f64) -> f64 {
    if x.is_finite() {
        x
    } else {
        fallback
    }
}

/// Fits `K_d` per texel (closed form), then `K_s`, `sigma` where a highlight was observed
/// (variable-projection LM), replaces them by a few shared materials
/// ([`FitParams::specular_sharing`], [`crate::materials`]), interpolates the rest over
/// `input.graph`, and reports.
/// Deterministic for any thread count. Errors only on inconsistent input sizes.
pub fn fit(input: &FitInput, params: &FitParams) -> Result<(Parameters, FitReport), FitError> {
    input.validate()?;
    let n = input.n_texels();
    let mut p = *params;
    let sigma_lo = finite_or(p.sigma_min, 0.0).max(1e-6);
    let sigma_hi = finite_or(p.sigma_max, 1.0).max(sigma_lo);
    let default_sigma = finite_or(p.default_sigma, sigma_lo).clamp(sigma_lo, sigma_hi);
    p.sigma_min = sigma_lo;
    p.sigma_max = sigma_hi;
    p.default_sigma = default_sigma;
    let noise = match p.noise {
        NoiseLevel::Auto => estimate_noise_unchecked(input, &p),
        NoiseLevel::Fixed(s) => finite_or(s.abs(), 0.0),
    };
    let threshold = finite_or((p.noise_k * noise).max(p.min_significant), 0.0);

    let outcomes: Vec<TexelOutcome> = (0..n)
        .into_par_iter()
        .map_init(
            || (Vec::new(), Vec::new()),
            |buf, t| fit_texel(input, t, &p, threshold, buf),
        )
        .collect();

    let mut kd = vec![[0.0f64; 3]; n];
    let mut spec = vec![[0.0, 0.0, 0.0, default_sigma]; n];
    let mut kd_known = vec![false; n];
    let mut spec_known = vec![false; n];
    let mut diffuse_rms = Vec::new();
    let mut specular_rms = Vec::new();
    let mut runs: Vec<(u32, StopReason)> = Vec::new();
    // Standard errors of the accepted fits per unit noise: (K_s luma, sigma).
    let mut unit_se: Vec<(f64, f64)> = Vec::new();
    for (t, o) in outcomes.iter().enumerate() {
        if let Some(d) = &o.diffuse {
            kd[t] = d.kd;
            kd_known[t] = true;
            diffuse_rms.push(d.rms);
        }
        if let Some((f, ok)) = &o.specular {
            runs.push((f.iterations, f.stop));
            if *ok {
                spec[t] = [f.ks[0], f.ks[1], f.ks[2], f.sigma];
                spec_known[t] = true;
                specular_rms.push(f.rms);
                let u = &f.unit_se;
                let ks = ((u.ks[0].powi(2) + u.ks[1].powi(2) + u.ks[2].powi(2)) / 3.0).sqrt();
                unit_se.push((ks, f.sigma * u.ln_sigma));
            }
        }
    }
    let materials = match p.specular_sharing {
        SpecularSharing::Materials | SpecularSharing::TexelKs => {
            share_materials(input, &spec_known, &mut spec, threshold, &p)
        }
        SpecularSharing::Texel => None,
    };
    let unreachable_spec = fill(&input.graph, input.positions, &spec_known, &mut spec);
    let unreachable_kd = fill(&input.graph, input.positions, &kd_known, &mut kd);
    let any_spec = spec_known.iter().any(|&k| k);

    let mut out = Parameters {
        kd: Vec::with_capacity(n),
        ks: Vec::with_capacity(n),
        sigma: Vec::with_capacity(n),
        status: Vec::with_capacity(n),
        normals: Vec::new(),
        lobe: p.specular,
    };
    // Finite in f32 too: clamp to [0, f32::MAX] before narrowing.
    let clean = |x: f64| finite_or(x, 0.0).clamp(0.0, f32::MAX as f64) as f32;
    for t in 0..n {
        out.kd
            .push([clean(kd[t][0]), clean(kd[t][1]), clean(kd[t][2])]);
        out.ks
            .push([clean(spec[t][0]), clean(spec[t][1]), clean(spec[t][2])]);
        out.sigma
            .push(finite_or(spec[t][3], default_sigma).clamp(sigma_lo, sigma_hi) as f32);
        out.status.push(if !kd_known[t] {
            TexelStatus::Unobserved
        } else if spec_known[t] {
            TexelStatus::Fitted
        } else if any_spec {
            TexelStatus::Interpolated
        } else {
            TexelStatus::DiffuseOnly
        });
    }
    let count = |s: TexelStatus| out.status.iter().filter(|&&x| x == s).count();
    let report = FitReport {
        n_texels: n,
        n_views: input.n_views(),
        fitted: count(TexelStatus::Fitted),
        interpolated: count(TexelStatus::Interpolated),
        diffuse_only: count(TexelStatus::DiffuseOnly),
        unobserved: count(TexelStatus::Unobserved),
        unreachable: unreachable_spec + unreachable_kd,
        noise_level: noise,
        significance_threshold: threshold,
        diffuse_residual: ResidualStats::of(&diffuse_rms),
        specular_residual: ResidualStats::of(&specular_rms),
        lm: LmSummary::of(&runs, specular_rms.len()),
        precision: SpecularPrecision::of(&unit_se, noise),
        materials,
    };
    Ok((out, report))
}
