//! Normals refined from the specular highlights, on the fitted lobe.
//!
//! The diffuse estimate ([`crate::normals`]) fixes a normal only across the arc of lights a
//! turntable sweeps; along the rotation axis it keeps the mesh's tilt. A highlight fixes the
//! normal in both directions and far more sharply: with a lobe a few degrees wide, the views
//! that saw it (and the views that did not) place the normal within a fraction of the lobe. On a
//! mesh coarser than the object the fitted texels' own `K_s`, `sigma` absorbed the normal's
//! error; with shared materials ([`crate::materials`]) the lobe is fixed, and the normal can be
//! fitted to it instead.
//!
//! # Estimate per texel
//!
//! For every texel that saw a highlight's peak ([`HighlightParams::min_highlights`] usable
//! specular observations above the fit's significance threshold, one of them within
//! [`FitParams::max_peak_offset`] lobe widths of the mirror direction: every texel whose own
//! specular fit was accepted, and those with one or two such observations, whose parameters
//! come from their neighbours), with its parameters ([`Parameters`]: the material's lobe after
//! sharing) fixed, the normal minimises
//!
//! `sum_v w_v (s_v - S_v(N))^2 / (W sigma_r^2 / n) + (angle(N, N_0) / prior)^2`
//!
//! over the cone of [`HighlightParams::max_deviation_deg`] around the current normal `N_0`:
//! `s_v` the luminance of the separated specular of the texel's usable specular observations
//! (the ones the specular fit used), `S_v` the model's, `w_v` the observation weights (`W` their
//! sum, `n` their count), `sigma_r` the larger of the specular noise level and
//! [`HighlightParams::relative_floor`] times the brightest observation (what the lobe's shape
//! misses). The search is a grid over the tangent-plane slopes, 1 degree apart, then two finer
//! grids around the best (a quarter and a sixteenth of a degree): the cost of a narrow lobe has
//! many local minima that a gradient method would stop in. Deterministic (no iteration order
//! enters; rayon, order preserving).
//!
//! # Neighbours
//!
//! Texels not searched (no highlight's peak seen) keep their normal plus the mean correction (a
//! rotation, as the difference of unit vectors) of their searched neighbours within [`HighlightParams::fill_rings`]
//! rings of the texel graph: a coarse mesh's error is smooth over a triangle, and relit views
//! put highlights where the captured views had none.

use nalgebra::Vector3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::input::{FitError, FitInput};
use crate::model::{ggx_lobe_dt, irradiance, specular_lobe, unit, ShadingGeometry, SpecularModel};
use crate::observe::{gather, lum, specular_usable, Obs};
use crate::params::{FitParams, Parameters, TexelStatus};
use crate::report::FitReport;

/// Settings of [`refine_from_highlights`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HighlightParams {
    /// Largest change of a normal (degrees; at most 60 is used).
    pub max_deviation_deg: f64,
    /// Width of the prior toward the current normal (degrees): a change by this much costs as
    /// much as one observation off by `sigma_r`.
    pub prior_deg: f64,
    /// Floor of the observation error relative to the texel's brightest specular observation.
    pub relative_floor: f64,
    /// Texels with at least this many usable specular observations above the fit's
    /// significance threshold, one of them near the lobe's peak, are searched (at least 1; a
    /// texel whose own fit was accepted saw at least [`FitParams::min_specular_obs`]). Texels
    /// that saw only a highlight's tail are not: there the lobe's shape (a Gaussian against a
    /// real coating's longer tail) would move the normal.
    pub min_highlights: usize,
    /// Rings of the texel graph over which unrefined texels take their refined neighbours' mean
    /// correction (0: none).
    pub fill_rings: u32,
}

impl Default for HighlightParams {
    fn default() -> Self {
        HighlightParams {
            max_deviation_deg: 6.0,
            prior_deg: 2.0,
            relative_floor: 0.1,
            min_highlights: 1,
            fill_rings: 3,
        }
    }
}

/// Figures of [`refine_from_highlights`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct HighlightReport {
    /// Texels whose normal was searched (they saw a highlight).
    pub searched: usize,
    /// Texels whose normal moved.
    pub moved: usize,
    /// Texels that took their neighbours' correction.
    pub filled: usize,
    /// Median and 90th percentile of the change over the searched texels (degrees).
    pub change_median_deg: f64,
    /// 90th percentile of the change (degrees).
    pub change_p90_deg: f64,
    /// Mean specular RMS over the searched texels before and after (linear radiance).
    pub rms_before: f64,
    /// After.
    pub rms_after: f64,
}

/// One specular observation with its unit directions toward the light and the viewer, their
/// half vector, and the luminance of `K_s E` (the lobe is scalar).
#[derive(Clone, Copy)]
struct HObs {
    l: Vector3<f64>,
    v: Vector3<f64>,
    h: Vector3<f64>,
    cos_d: f64,
    ke: f64,
    s: f64,
    w: f64,
}

/// The scalar lobe of `model`, as [`crate::model::specular_geom`] scales `K_s E` by it.
fn lobe(model: SpecularModel, sigma: f64, g: &ShadingGeometry) -> f64 {
    match model {
        SpecularModel::TorranceSparrow if g.cos_i <= 0.0 => 0.0,
        SpecularModel::TorranceSparrow => specular_lobe(sigma, g.alpha, g.cos_r),
        SpecularModel::Ggx => ggx_lobe_dt(sigma, g).0,
    }
}

/// Weighted squared error of the model's specular luminance for unit normal `n`. The geometry
/// is built from the precomputed unit vectors (what [`ShadingGeometry::new`] computes, without
/// normalising three vectors per observation and candidate).
fn specular_sse(n: &Vector3<f64>, obs: &[HObs], sigma: f64, model: SpecularModel) -> f64 {
    let mut sse = 0.0;
    for o in obs {
        let g = ShadingGeometry {
            cos_i: n.dot(&o.l),
            cos_r: n.dot(&o.v),
            alpha: angle(n, &o.h),
            cos_d: o.cos_d,
        };
        let r = o.s - o.ke * lobe(model, sigma, &g);
        sse += o.w * r * r;
    }
    sse
}

fn angle(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}

/// Result of one texel's search: the normal, its change (radians), RMS before and after.
struct Searched {
    n: Vector3<f64>,
    change: f64,
    rms: (f64, f64),
}

fn search_texel(
    input: &FitInput,
    fitted: &Parameters,
    t: usize,
    fp: &FitParams,
    hp: &HighlightParams,
    (noise, threshold): (f64, f64),
    buf: &mut Vec<Obs>,
) -> Option<Searched> {
    if fitted.status.get(t)? == &TexelStatus::Unobserved {
        return None;
    }
    gather(input, t, fp, buf);
    // The highlights seen, and whether one lay near the lobe's peak (as the fit accepts its
    // own: within `max_peak_offset` widths of the mirror direction).
    let sigma = fitted.sigma[t] as f64;
    let (mut highlights, mut peak_seen) = (0usize, false);
    for o in buf.iter() {
        if specular_usable(o, fp) && lum(&o.s) > threshold {
            highlights += 1;
            peak_seen |= o.g.alpha <= fp.max_peak_offset * sigma;
        }
    }
    if highlights < hp.min_highlights.max(1) || !peak_seen {
        return None;
    }
    let n0 = unit(&input.normals[t])?;
    let pos = input.positions[t];
    let ks = fitted.ks[t].map(|k| k as f64);
    let obs: Vec<HObs> = buf
        .iter()
        .filter(|o| specular_usable(o, fp))
        .filter_map(|o| {
            let view = &input.views[o.view];
            let (l, e) = irradiance(&view.light, &pos);
            let l = unit(&l)?;
            let v = unit(&(view.camera_center - pos))?;
            let h = unit(&(l + v))?;
            Some(HObs {
                l,
                v,
                h,
                cos_d: l.dot(&h),
                ke: lum(&[ks[0] * e[0], ks[1] * e[1], ks[2] * e[2]]),
                s: lum(&o.s),
                w: o.w,
            })
        })
        .collect();
    if obs.is_empty() {
        return None;
    }
    let wsum: f64 = obs.iter().map(|o| o.w).sum();
    let peak = obs.iter().map(|o| o.s.abs()).fold(0.0, f64::max);
    let sr = noise.max(hp.relative_floor * peak).max(1e-12);
    // Cost normalised so that one observation of mean weight off by `sr` costs 1.
    let scale = obs.len() as f64 / (wsum * sr * sr);
    let prior = hp.prior_deg.to_radians().max(1e-9);
    // At most 60 degrees: the slopes' tangents stay finite.
    let max_dev = hp.max_deviation_deg.clamp(0.0, 60.0).to_radians();
    // Observations whose half vector lies farther from every candidate than the lobe reaches
    // (4 widths of Torrance–Sparrow's Gaussian: 3e-4 of its peak; 6 roughnesses of GGX's
    // tail: 7e-4) add the same cost to every candidate: searched without them (measured 3x
    // faster on spot-36-coarse), scored with them.
    let reach = max_dev
        + sigma
            * match fp.specular {
                SpecularModel::TorranceSparrow => 4.0,
                SpecularModel::Ggx => 6.0,
            };
    let near: Vec<HObs> = obs
        .iter()
        .filter(|o| angle(&n0, &o.h) <= reach)
        .copied()
        .collect();
    // Tangent frame at n0.
    let a = if n0.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let t1 = (a - n0 * n0.dot(&a)).normalize();
    let t2 = n0.cross(&t1);
    let at = |x: f64, y: f64| -> Vector3<f64> { (n0 + t1 * x.tan() + t2 * y.tan()).normalize() };
    let cost = |x: f64, y: f64| -> f64 {
        if x * x + y * y > max_dev * max_dev {
            return f64::INFINITY;
        }
        specular_sse(&at(x, y), &near, sigma, fp.specular) * scale
            + (x * x + y * y) / (prior * prior)
    };
    let c0 = cost(0.0, 0.0);
    let sse0 = specular_sse(&n0, &obs, sigma, fp.specular);
    let (mut bx, mut by, mut bc) = (0.0, 0.0, c0);
    let step0 = 1.0f64.to_radians();
    let k = (max_dev / step0).floor() as i32;
    for i in -k..=k {
        for j in -k..=k {
            let (x, y) = (i as f64 * step0, j as f64 * step0);
            let c = cost(x, y);
            if c < bc {
                (bx, by, bc) = (x, y, c);
            }
        }
    }
    for level in 1..=2 {
        let step = step0 / 4f64.powi(level);
        let (cx, cy) = (bx, by);
        for i in -4..=4 {
            for j in -4..=4 {
                let (x, y) = (cx + i as f64 * step, cy + j as f64 * step);
                let c = cost(x, y);
                if c < bc {
                    (bx, by, bc) = (x, y, c);
                }
            }
        }
    }
    let n = at(bx, by);
    let sse1 = specular_sse(&n, &obs, sigma, fp.specular);
    Some(Searched {
        n,
        change: angle(&n, &n0),
        rms: ((sse0 / wsum).sqrt(), (sse1 / wsum).sqrt()),
    })
}

/// Normals of `input` refined from the highlights on the lobes of `fitted` (see the module
/// documentation); `report` is the fit's, for the specular noise level and significance
/// threshold.
/// Texels that were not searched keep `input.normals` (or their neighbours' correction).
pub fn refine_from_highlights(
    input: &FitInput,
    fitted: &Parameters,
    report: &FitReport,
    fit: &FitParams,
    params: &HighlightParams,
) -> Result<(Vec<Vector3<f64>>, HighlightReport), FitError> {
    input.validate()?;
    let n = input.n_texels();
    if fitted.status.len() != n || fitted.ks.len() != n || fitted.sigma.len() != n {
        return Err(FitError::InvalidInput {
            field: "fitted".into(),
            reason: format!(
                "parameters for {} texels, the input has {n}",
                fitted.status.len()
            ),
        });
    }
    let levels = (report.noise_level, report.significance_threshold);
    let searched: Vec<Option<Searched>> = (0..n)
        .into_par_iter()
        .map_init(Vec::new, |buf, t| {
            search_texel(input, fitted, t, fit, params, levels, buf)
        })
        .collect();
    let mut normals: Vec<Vector3<f64>> = input.normals.to_vec();
    let mut known = vec![false; n];
    for (t, s) in searched.iter().enumerate() {
        if let Some(s) = s {
            normals[t] = s.n;
            known[t] = true;
        }
    }
    let filled = fill_corrections(input, &known, &mut normals, params.fill_rings);
    let mut changes = Vec::new();
    let (mut before, mut after) = (0.0, 0.0);
    let mut moved = 0;
    for s in searched.iter().flatten() {
        changes.push(s.change.to_degrees());
        before += s.rms.0;
        after += s.rms.1;
        if s.change > 0.0 {
            moved += 1;
        }
    }
    changes.sort_by(f64::total_cmp);
    let pct = |q: f64| {
        if changes.is_empty() {
            0.0
        } else {
            changes[((changes.len() - 1) as f64 * q).round() as usize]
        }
    };
    let m = changes.len().max(1) as f64;
    Ok((
        normals,
        HighlightReport {
            searched: changes.len(),
            moved,
            filled,
            change_median_deg: pct(0.5),
            change_p90_deg: pct(0.9),
            rms_before: before / m,
            rms_after: after / m,
        },
    ))
}

/// Unrefined texels within `rings` of refined ones take the mean correction `N - N_0` of the
/// refined texels reached (ring by ring, Jacobi), renormalised. Returns how many took one.
fn fill_corrections(
    input: &FitInput,
    known: &[bool],
    normals: &mut [Vector3<f64>],
    rings: u32,
) -> usize {
    let n = known.len();
    let mut corr: Vec<Option<Vector3<f64>>> = (0..n)
        .map(|t| known[t].then(|| normals[t] - input.normals[t]))
        .collect();
    let mut filled = 0;
    for _ in 0..rings {
        let next: Vec<Option<Vector3<f64>>> = (0..n)
            .into_par_iter()
            .map(|t| {
                if corr[t].is_some() {
                    return corr[t];
                }
                let mut acc = Vector3::zeros();
                let mut k = 0usize;
                for &j in input.graph.of(t) {
                    if let Some(c) = corr[j as usize] {
                        acc += c;
                        k += 1;
                    }
                }
                (k > 0).then(|| acc / k as f64)
            })
            .collect();
        corr = next;
    }
    for t in 0..n {
        if known[t] {
            continue;
        }
        if let Some(c) = corr[t] {
            if let Some(u) = unit(&(input.normals[t] + c)) {
                normals[t] = u;
                filled += 1;
            }
        }
    }
    filled
}
