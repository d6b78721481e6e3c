//! Per-texel normals estimated jointly with `K_d` from the separated diffuse observations:
//! photometric stereo with the known light of every view.
//!
//! # Model
//!
//! The diffuse model of the crate ([`crate::lambert`], as [`crate::shade_texels`] evaluates it):
//! `I_d,c = K_d,c * E_c * max(0, N . L)` with `(L, E) = Light::incident(p)` (unit direction
//! toward the light, irradiance including `1 / r^2` for a point light). Per observation the
//! channel sum `y = sum_c I_d,c / sum_c E_c = rho (N . L)` with `rho = sum_c K_d,c E_c / sum_c E_c`
//! (constant over views for a light of constant colour), so the scaled normal `b = rho N` is
//! linear in the data.
//!
//! # Estimate per texel
//!
//! Usable observations: weight > 0 and finite, `lit` (no cast shadow), finite data,
//! `cos(theta_r) > min_cos_r` with the mesh normal (grazing views are what the unwrap measures
//! worst), and `N . L > min_cos_i` with the current estimate (attached shadows are not linear).
//! Weights: the observation weight (times `cos(theta_r)` with `cos_r_weighting`, as the `K_d`
//! fit does; off by default, since it narrows the arc of lights that constrains `N`), times
//! robust weights. Iteratively reweighted
//! least squares (IRLS, Cauchy weights on the residual over a MAD scale; the brightest and the
//! darkest tails of the residuals trimmed: specular leakage and missed shadows) solves
//!
//! `min_b  sum_v w_v (y_v - b . L_v)^2 / W + lambda_p |b - s N_mesh|^2 + lambda_s |b - s N_nbr|^2`
//!
//! (`W = sum w_v`, `s` the current `rho`, `N_nbr` the texel's mesh normal plus the mean
//! correction `N - N_mesh` of its refined neighbours in the previous round, normalised): a
//! Tikhonov prior toward the mesh normal and a smoothness term over the [`TexelGraph`] that
//! smooths the correction, not the mesh's own curvature. The texel falls back to the mesh normal when fewer than `min_obs`
//! observations are usable, when the weighted light-direction matrix `sum w L L^T / W` is ill
//! conditioned (smallest over largest eigenvalue below `min_rcond`: the lights seen do not
//! constrain `N`), or when the estimate leaves the cone of `max_deviation_deg` around the mesh
//! normal. `K_d` then follows per channel in closed form for the chosen normal (the same
//! weighted least squares as [`crate::fit`]), with the final robust weights.
//!
//! # Directions the lights do not constrain
//!
//! On a turntable every light a texel sees lies at about one elevation in the object's frame:
//! the light directions sweep an arc around the rotation axis. Across the axis, `N . L` varies
//! over the arc and fixes the normal; along it, the tilt changes only the mean level of the
//! observations, the same as `rho` and as any fall-off the Lambertian model lacks (a coat's
//! Fresnel transmission, light between parts of the object). With
//! [`NormalParams::fix_weak_direction`] ([`NormalParams::constrained`], the pipeline's setting)
//! the solve is restricted to `b = x0 N_mesh + x1 u`, `u` the tangent perpendicular to the
//! direction along which the texel's usable light directions vary least (smallest eigenvalue of
//! their weighted covariance): the normal keeps the mesh's tilt along that direction and is
//! refined across it. The condition test then applies to the 2 x 2 restricted light matrix.
//!
//! # Rounds
//!
//! Round 0 solves every texel with the prior only; each later round recomputes the smoothness
//! targets from the previous round's normals (Jacobi: no texel reads a value of its own round), so
//! the result does not depend on the order or the number of threads (rayon, order preserving).
//! Rounds stop when no refined normal moved more than `tol_deg`, or after `rounds`.
//!
//! # Layout
//!
//! [`NormalInput`] takes the observations in either layout: [`Layout::TexelMajor`]
//! `[texel * n_views + view]` (the texel-view layout of the pipeline) or [`Layout::ViewMajor`]
//! `[view * n_texels + texel]` (the layout of [`FitInput`], see [`NormalInput::from_fit_input`]).

use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};
use rayon::prelude::*;
use serde::Serialize;

use crate::input::{FitError, FitInput, TexelGraph, ViewCondition};
use crate::interpolate::fill;
use crate::model::unit;

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> FitError {
    FitError::InvalidInput {
        field: field.into(),
        reason: reason.into(),
    }
}

/// Order of the per-observation arrays of a [`NormalInput`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Layout {
    /// `[texel * n_views + view]`: each texel's views contiguous.
    TexelMajor,
    /// `[view * n_texels + texel]`: each view's texels contiguous (as [`FitInput`]).
    ViewMajor,
}

impl Layout {
    /// Index of `(texel, view)` in an array of `n_texels x n_views` entries.
    pub fn index(self, texel: usize, view: usize, n_texels: usize, n_views: usize) -> usize {
        match self {
            Layout::TexelMajor => texel * n_views + view,
            Layout::ViewMajor => view * n_texels + texel,
        }
    }
}

/// Input of [`estimate_normals`]: per-texel geometry, per-view conditions and the diffuse
/// observations, as plain borrowed arrays in the order given by `layout`.
#[derive(Debug, Clone, Copy)]
pub struct NormalInput<'a> {
    /// Texel centres in world coordinates.
    pub positions: &'a [Point3<f64>],
    /// Mesh (interpolated) normals: the prior and the fallback.
    pub normals: &'a [Vector3<f64>],
    /// Per view: camera centre and light.
    pub views: &'a [ViewCondition],
    /// Separated diffuse component, linear radiance; `n_texels x n_views` in `layout` order.
    pub diffuse: &'a [[f32; 3]],
    /// Observation weight; 0 = unobserved. Same order.
    pub weight: &'a [f32],
    /// `false` = texel in cast shadow in that view. Same order.
    pub lit: &'a [bool],
    /// Order of `diffuse`, `weight` and `lit`.
    pub layout: Layout,
    /// Surface neighbours of the texels.
    pub graph: TexelGraph<'a>,
}

impl<'a> NormalInput<'a> {
    /// The normal-estimation view of a [`FitInput`] (view-major arrays, its normals as prior).
    pub fn from_fit_input(input: &FitInput<'a>) -> Self {
        Self {
            positions: input.positions,
            normals: input.normals,
            views: input.views,
            diffuse: input.diffuse,
            weight: input.weight,
            lit: input.lit,
            layout: Layout::ViewMajor,
            graph: input.graph,
        }
    }

    /// Number of texels.
    pub fn n_texels(&self) -> usize {
        self.positions.len()
    }

    /// Number of views.
    pub fn n_views(&self) -> usize {
        self.views.len()
    }

    fn idx(&self, t: usize, v: usize) -> usize {
        self.layout.index(t, v, self.n_texels(), self.n_views())
    }

    /// Checks that all lengths agree and the graph is well formed.
    pub fn validate(&self) -> Result<(), FitError> {
        let n = self.n_texels();
        if self.normals.len() != n {
            return Err(invalid(
                "normals",
                format!("length {} != positions length {n}", self.normals.len()),
            ));
        }
        if n > u32::MAX as usize {
            return Err(FitError::Limit {
                what: format!("{n} texels exceed the u32 index range of the graph"),
            });
        }
        let m = self
            .views
            .len()
            .checked_mul(n)
            .ok_or_else(|| FitError::Limit {
                what: format!(
                    "views ({}) x texels ({n}) overflows usize",
                    self.views.len()
                ),
            })?;
        for (name, len) in [
            ("diffuse", self.diffuse.len()),
            ("weight", self.weight.len()),
            ("lit", self.lit.len()),
        ] {
            if len != m {
                return Err(invalid(
                    name,
                    format!("length {len} != views x texels = {m}"),
                ));
            }
        }
        self.graph.validate(n)
    }
}

/// Settings of [`estimate_normals`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NormalParams {
    /// Observations with `N . L` at or below this (current estimate) count as unlit.
    pub min_cos_i: f64,
    /// Observations with `cos(theta_r)` (mesh normal) at or below this are too grazing.
    pub min_cos_r: f64,
    /// Fewer usable observations than this: mesh normal.
    pub min_obs: usize,
    /// Weight observations by `cos(theta_r)` of the mesh normal (as the `K_d` fit does); off, all
    /// usable observations count alike (a wider arc of lights, better conditioned).
    pub cos_r_weighting: bool,
    /// Smallest accepted ratio of the smallest to the largest eigenvalue of the weighted
    /// light-direction matrix; below it the lights do not constrain `N` (mesh normal).
    pub min_rcond: f64,
    /// Weight of the Tikhonov prior toward the mesh normal (relative to the data term, whose
    /// light matrix has trace 1).
    pub prior_weight: f64,
    /// Weight of the smoothness term toward the neighbours' mean correction.
    pub smooth_weight: f64,
    /// Maximum number of rounds (round 0 without, later rounds with the smoothness term).
    pub rounds: u32,
    /// IRLS iterations per texel and round.
    pub irls_iterations: u32,
    /// Cauchy constant in units of the robust residual scale.
    pub cauchy_k: f64,
    /// Floor of the robust residual scale, relative to the mean of `y` (keeps exact data from
    /// producing arbitrary weights).
    pub scale_floor: f64,
    /// Fraction of the usable observations with the largest positive residuals dropped
    /// (specular leakage, interreflection).
    pub trim_bright: f64,
    /// Fraction with the most negative residuals dropped (missed cast shadows).
    pub trim_dark: f64,
    /// An estimate farther than this (degrees) from the mesh normal is rejected (mesh normal).
    pub max_deviation_deg: f64,
    /// Rounds stop when no refined normal moved by more than this (degrees).
    pub tol_deg: f64,
    /// Refractive index of a dielectric coat over the diffuse layer (plastics, paints, glazes:
    /// about 1.5), whose Fresnel transmission `(1 - F(theta_i)) (1 - F(theta_r))` darkens the
    /// diffuse toward grazing angles; the estimate then fits `rho T_i T_r (N . L)` and is not
    /// tilted by that fall-off. 0: a bare Lambertian surface.
    pub fresnel_ior: f64,
    /// Refine the normal only where the lights' variation constrains it: per texel, the
    /// direction along which its usable light directions vary least (on a turntable, the
    /// rotation axis) is found from their weighted covariance, and the normal keeps the mesh
    /// normal's tilt toward it. Along that direction `N . L` changes only the mean level of the
    /// observations, which any non-Lambertian fall-off moves as well; see [`estimate_normals`].
    pub fix_weak_direction: bool,
}

impl Default for NormalParams {
    fn default() -> Self {
        Self {
            min_cos_i: 0.15,
            min_cos_r: 0.15,
            min_obs: 6,
            cos_r_weighting: false,
            min_rcond: 1e-3,
            prior_weight: 1e-4,
            smooth_weight: 0.002,
            rounds: 8,
            irls_iterations: 6,
            cauchy_k: 2.385,
            scale_floor: 1e-3,
            trim_bright: 0.05,
            trim_dark: 0.05,
            max_deviation_deg: 60.0,
            tol_deg: 0.01,
            fresnel_ior: 0.0,
            fix_weak_direction: false,
        }
    }
}

impl NormalParams {
    /// The estimate of `--normals photometric`: the normal refined only in the directions in
    /// which a texel's lights vary ([`NormalParams::fix_weak_direction`]), with a stronger prior
    /// toward the mesh normal (0.1) and smoothing (0.05), and fewer rounds (4) and IRLS
    /// iterations (3), than [`NormalParams::default`], which refines every direction with weak
    /// regularization (right for a Lambertian surface lit from several elevations). Measured on the fixtures rendered with a coated material
    /// (docs/RESULTS.md, "Photometric normals across the lights' arc"): the unconstrained estimate
    /// tilts every normal along the turntable axis; this one does not.
    pub fn constrained() -> Self {
        Self {
            prior_weight: 0.1,
            smooth_weight: 0.05,
            fix_weak_direction: true,
            rounds: 4,
            irls_iterations: 3,
            ..Self::default()
        }
    }
}

/// How a texel got its normal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum NormalStatus {
    /// Estimated from its observations.
    Refined,
    /// Mesh normal: the lights seen do not constrain `N` (ill-conditioned light matrix).
    IllConditioned,
    /// Mesh normal: fewer than `min_obs` usable observations (`K_d` still fitted when any).
    TooFewObservations,
    /// Mesh normal: the estimate left the accepted cone or had no positive albedo.
    Rejected,
    /// No usable observation at all; `K_d` interpolated over the graph.
    Unobserved,
}

/// Why the rounds stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, serde::Deserialize)]
pub enum NormalStop {
    /// No refined normal moved by more than `tol_deg` in the last round.
    Converged,
    /// `rounds` reached.
    MaxRounds,
    /// No texel could be refined (nothing to iterate).
    NothingRefined,
}

/// Result of [`estimate_normals`].
#[derive(Debug, Clone, PartialEq)]
pub struct NormalEstimate {
    /// Unit normal per texel (the mesh normal where not refined; `+z` where the mesh normal is
    /// degenerate).
    pub normals: Vec<Vector3<f64>>,
    /// `K_d` per texel for that normal; finite, >= 0.
    pub kd: Vec<[f32; 3]>,
    /// Provenance of each texel's normal.
    pub status: Vec<NormalStatus>,
}

/// Summary of one [`estimate_normals`] run.
#[derive(Debug, Clone, PartialEq, Default, Serialize, serde::Deserialize)]
pub struct NormalReport {
    /// Texels in the input.
    pub n_texels: usize,
    /// Views in the input.
    pub n_views: usize,
    /// Rounds run (including round 0).
    pub rounds: u32,
    /// Total IRLS iterations over all texels and rounds.
    pub irls_iterations: u64,
    /// Mean over refined texels of the final objective (robust data term plus regularizers,
    /// divided by `rho^2`: dimensionless).
    pub cost: f64,
    /// Largest change of a refined normal in the last round (degrees).
    pub last_change_deg: f64,
    /// Texels with status `Refined`.
    pub refined: usize,
    /// Texels observed but with the mesh normal (ill-conditioned, too few, rejected).
    pub fallback: usize,
    /// Of those, ill-conditioned.
    pub ill_conditioned: usize,
    /// Of those, too few usable observations.
    pub too_few: usize,
    /// Of those, rejected estimates.
    pub rejected: usize,
    /// Texels without any usable observation.
    pub unobserved: usize,
    /// `refined / n_texels` (0 without texels).
    pub fraction_refined: f64,
    /// `fallback / n_texels`.
    pub fraction_fallback: f64,
    /// Median angle between estimated and mesh normal over refined texels (degrees).
    pub deviation_median_deg: f64,
    /// 90th percentile of that angle (degrees).
    pub deviation_p90_deg: f64,
    /// Why the rounds stopped.
    pub stop: Option<NormalStop>,
}

/// One usable-candidate observation of a texel.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Obs {
    /// Unit direction toward the light.
    l: Vector3<f64>,
    /// Irradiance per channel.
    pub(crate) e: [f64; 3],
    /// Diffuse observation per channel.
    pub(crate) d: [f64; 3],
    /// `sum d / sum E`.
    y: f64,
    /// Observation weight (x `cos(theta_r)` of the mesh normal with `cos_r_weighting`).
    pub(crate) w: f64,
    /// Fresnel transmission toward the camera (mesh normal; 1 without a coat).
    t_r: f64,
}

/// Unpolarized Fresnel transmittance `1 - F` of a dielectric of index `eta` for a ray at
/// `cos_theta` from the normal on the outside (by reciprocity also the exit toward a viewer at
/// that angle). 1 for `eta <= 0` (no coat).
pub fn fresnel_transmission(cos_theta: f64, eta: f64) -> f64 {
    if eta <= 0.0 {
        return 1.0;
    }
    let ci = cos_theta.clamp(0.0, 1.0);
    let st2 = (1.0 - ci * ci) / (eta * eta);
    if st2 >= 1.0 {
        return 0.0;
    }
    let ct = (1.0 - st2).sqrt();
    let rs = (ci - eta * ct) / (ci + eta * ct);
    let rp = (eta * ci - ct) / (eta * ci + ct);
    let f = 0.5 * (rs * rs + rp * rp);
    if f.is_finite() {
        (1.0 - f).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

impl Obs {
    /// The diffuse shading factor for normal `n`: `T_i T_r (n . L)` (just `n . L` without a coat).
    pub(crate) fn shade(&self, n: &Vector3<f64>, eta: f64) -> f64 {
        let c = n.dot(&self.l);
        c * self.factor(c, eta)
    }
    /// `T_i T_r` at `c = n . L`.
    fn factor(&self, c: f64, eta: f64) -> f64 {
        if eta > 0.0 {
            fresnel_transmission(c, eta) * self.t_r
        } else {
            1.0
        }
    }
}

/// Which views an estimate uses: all, or those of one parity (the hold-out check of
/// [`crate::holdout`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Views {
    All,
    Even,
    Odd,
}

impl Views {
    pub(crate) fn has(self, v: usize) -> bool {
        match self {
            Views::All => true,
            Views::Even => v.is_multiple_of(2),
            Views::Odd => !v.is_multiple_of(2),
        }
    }
}

/// Fills `out` with the observations of texel `t` in `views` that pass the tests not depending
/// on the estimate (weight, lit, finite, not grazing for the mesh normal `n0`).
pub(crate) fn gather(
    inp: &NormalInput,
    views: Views,
    t: usize,
    n0: &Vector3<f64>,
    p: &NormalParams,
    out: &mut Vec<Obs>,
) {
    out.clear();
    let pos = inp.positions[t];
    if !pos.iter().all(|c| c.is_finite()) {
        return;
    }
    for (v, view) in inp.views.iter().enumerate().filter(|(v, _)| views.has(*v)) {
        let i = inp.idx(t, v);
        let w = inp.weight[i] as f64;
        if !(w > 0.0 && w.is_finite() && inp.lit[i]) {
            continue;
        }
        let dr = inp.diffuse[i];
        let d = [dr[0] as f64, dr[1] as f64, dr[2] as f64];
        if !d.iter().all(|x| x.is_finite()) {
            continue;
        }
        let Some(vdir) = unit(&(view.camera_center - pos)) else {
            continue;
        };
        let cos_r = n0.dot(&vdir);
        if cos_r <= p.min_cos_r {
            continue;
        }
        let (l, e) = view.light.incident(&pos);
        let es = e[0] + e[1] + e[2];
        if !(es > 0.0 && es.is_finite() && e.iter().all(|x| *x >= 0.0)) {
            continue;
        }
        let Some(l) = unit(&l) else {
            continue;
        };
        out.push(Obs {
            l,
            e,
            d,
            y: (d[0] + d[1] + d[2]) / es,
            w: if p.cos_r_weighting { w * cos_r } else { w },
            t_r: if p.fresnel_ior > 0.0 {
                fresnel_transmission(cos_r, p.fresnel_ior)
            } else {
                1.0
            },
        });
    }
}

/// State of one texel between rounds.
#[derive(Debug, Clone, Copy)]
struct TexelState {
    normal: Vector3<f64>,
    rho: f64,
    kd: [f64; 3],
    status: NormalStatus,
    cost: f64,
    irls: u32,
}

/// `K_d` per channel in closed form for normal `n` over the observations with robust weights
/// `rw` (`None` = 1): `sum(w x d) / sum(w x^2)`, `x = E_c (n . L)`, only `n . L > min_cos_i`.
fn kd_for(
    obs: &[Obs],
    rw: Option<&[f64]>,
    n: &Vector3<f64>,
    min_cos_i: f64,
    eta: f64,
) -> Option<[f64; 3]> {
    let mut sxx = [0.0f64; 3];
    let mut sxd = [0.0f64; 3];
    let mut any = false;
    for (k, o) in obs.iter().enumerate() {
        let c = n.dot(&o.l);
        if c <= min_cos_i {
            continue;
        }
        let w = o.w * rw.map_or(1.0, |r| r[k]);
        if w <= 0.0 {
            continue;
        }
        any = true;
        let c = c * o.factor(c, eta);
        for ch in 0..3 {
            let x = o.e[ch] * c;
            sxx[ch] += w * x * x;
            sxd[ch] += w * x * o.d[ch];
        }
    }
    if !any || !sxx.iter().all(|v| *v > 1e-300 && v.is_finite()) {
        return None;
    }
    Some(std::array::from_fn(|c| {
        let k = sxd[c] / sxx[c];
        if k.is_finite() {
            k.max(0.0)
        } else {
            0.0
        }
    }))
}

/// Median of `v` (reordered); 0 when empty.
fn median_in_place(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The mesh-normal outcome of a texel with `status`.
fn fallback(obs: &[Obs], n0: &Vector3<f64>, p: &NormalParams, status: NormalStatus) -> TexelState {
    let kd = kd_for(obs, None, n0, p.min_cos_i, p.fresnel_ior);
    TexelState {
        normal: *n0,
        rho: 0.0,
        kd: kd.unwrap_or([0.0; 3]),
        status: if kd.is_some() {
            status
        } else {
            NormalStatus::Unobserved
        },
        cost: 0.0,
        irls: 0,
    }
}

/// Scratch buffers of one worker.
#[derive(Default)]
struct Scratch {
    obs: Vec<Obs>,
    sel: Vec<usize>,
    rw: Vec<f64>,
    fac: Vec<f64>,
    res: Vec<f64>,
    tmp: Vec<f64>,
}

/// Solves texel `t` starting from `start` (normal, rho), with the smoothness target `smooth`.
fn solve_texel(
    inp: &NormalInput,
    views: Views,
    t: usize,
    start: Option<(Vector3<f64>, f64)>,
    smooth: Option<Vector3<f64>>,
    p: &NormalParams,
    sc: &mut Scratch,
) -> TexelState {
    let Some(n0) = unit(&inp.normals[t]) else {
        return TexelState {
            normal: Vector3::z(),
            rho: 0.0,
            kd: [0.0; 3],
            status: NormalStatus::Unobserved,
            cost: 0.0,
            irls: 0,
        };
    };
    gather(inp, views, t, &n0, p, &mut sc.obs);
    let obs = &sc.obs;
    if obs.is_empty() {
        return fallback(obs, &n0, p, NormalStatus::Unobserved);
    }
    if obs.len() < p.min_obs.max(3) {
        return fallback(obs, &n0, p, NormalStatus::TooFewObservations);
    }
    let (mut n, mut s) = match start {
        Some((n, s)) if s > 0.0 => (n, s),
        _ => {
            // rho of the mesh-normal fit.
            let Some(kd) = kd_for(obs, None, &n0, p.min_cos_i, p.fresnel_ior) else {
                return fallback(obs, &n0, p, NormalStatus::TooFewObservations);
            };
            let (mut num, mut den) = (0.0, 0.0);
            for o in obs {
                num += kd[0] * o.e[0] + kd[1] * o.e[1] + kd[2] * o.e[2];
                den += o.e[0] + o.e[1] + o.e[2];
            }
            (n0, num / den)
        }
    };
    if !(s > 0.0 && s.is_finite()) {
        return fallback(obs, &n0, p, NormalStatus::Rejected);
    }
    let lp = p.prior_weight.max(0.0);
    let ls = if smooth.is_some() {
        p.smooth_weight.max(0.0)
    } else {
        0.0
    };
    let ns = smooth.unwrap_or(n0);
    let cos_max = p.max_deviation_deg.to_radians().cos();
    let eta = p.fresnel_ior;
    sc.rw.clear();
    sc.rw.resize(obs.len(), 1.0);
    let mut cost = 0.0;
    let mut iters = 0u32;
    for it in 0..p.irls_iterations.max(1) {
        iters += 1;
        // Select by the current estimate; residuals of the current b.
        sc.sel.clear();
        sc.res.clear();
        for (k, o) in obs.iter().enumerate() {
            if n.dot(&o.l) > p.min_cos_i {
                sc.sel.push(k);
                sc.res.push(o.y - s * o.shade(&n, eta));
            }
        }
        if sc.sel.len() < p.min_obs.max(3) {
            return fallback(obs, &n0, p, NormalStatus::TooFewObservations);
        }
        // Robust weights from the residuals of the current estimate (all 1 in the first pass).
        sc.rw.iter_mut().for_each(|w| *w = 0.0);
        if it == 0 {
            for &k in &sc.sel {
                sc.rw[k] = 1.0;
            }
        } else {
            sc.tmp.clear();
            sc.tmp.extend_from_slice(&sc.res);
            let med = median_in_place(&mut sc.tmp);
            for x in sc.tmp.iter_mut() {
                *x = (*x - med).abs();
            }
            let mad = 1.4826 * median_in_place(&mut sc.tmp);
            let ymean = sc.sel.iter().map(|&k| obs[k].y.abs()).sum::<f64>() / sc.sel.len() as f64;
            let scale = mad.max(p.scale_floor * ymean).max(1e-300);
            let c = p.cauchy_k.max(1e-6) * scale;
            for (j, &k) in sc.sel.iter().enumerate() {
                let r = sc.res[j] / c;
                sc.rw[k] = 1.0 / (1.0 + r * r);
            }
            // Trim the tails by rank (ties broken by view order: deterministic).
            let m = sc.sel.len();
            let nb = (p.trim_bright.clamp(0.0, 0.45) * m as f64).floor() as usize;
            let nd = (p.trim_dark.clamp(0.0, 0.45) * m as f64).floor() as usize;
            if nb + nd > 0 && m - nb - nd >= p.min_obs.max(3) {
                let mut order: Vec<usize> = (0..m).collect();
                order.sort_by(|&a, &b| sc.res[a].total_cmp(&sc.res[b]).then(a.cmp(&b)));
                for &j in order[..nd].iter().chain(&order[m - nb..]) {
                    sc.rw[sc.sel[j]] = 0.0;
                }
            }
        }
        // Normal equations.
        let mut a = Matrix3::zeros();
        let mut r = Vector3::zeros();
        let mut wsum = 0.0;
        // The coat's transmission at the current estimate scales each regressor (fixed point).
        sc.fac.clear();
        sc.fac.resize(obs.len(), 1.0);
        for &k in &sc.sel {
            let o = &obs[k];
            let m = o.factor(n.dot(&o.l), eta);
            sc.fac[k] = m;
            let w = o.w * sc.rw[k];
            let x = o.l * m;
            a += x * x.transpose() * w;
            r += x * (w * o.y);
            wsum += w;
        }
        if !(wsum > 0.0 && wsum.is_finite()) {
            return fallback(obs, &n0, p, NormalStatus::TooFewObservations);
        }
        a /= wsum;
        r /= wsum;
        let eig = a.symmetric_eigenvalues();
        let (emin, emax) = eig.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &e| {
            (lo.min(e), hi.max(e))
        });
        if !(emax > 0.0 && emin / emax >= p.min_rcond) {
            return fallback(obs, &n0, p, NormalStatus::IllConditioned);
        }
        let lhs = a + Matrix3::identity() * (lp + ls);
        let rhs = r + n0 * (lp * s) + ns * (ls * s);
        let b = if p.fix_weak_direction {
            let Some(u) = free_tangent(obs, &sc.sel, &sc.rw, &n0) else {
                return fallback(obs, &n0, p, NormalStatus::IllConditioned);
            };
            // b = x0 n0 + x1 u: the normal equations restricted to that plane.
            let basis = nalgebra::Matrix3x2::from_columns(&[n0, u]);
            let l2 = basis.transpose() * lhs * basis;
            let r2 = basis.transpose() * rhs;
            let a2 = basis.transpose() * a * basis;
            let e2 = a2.symmetric_eigenvalues();
            let (lo, hi) = (e2[0].min(e2[1]), e2[0].max(e2[1]));
            if !(hi > 0.0 && lo / hi >= p.min_rcond) {
                return fallback(obs, &n0, p, NormalStatus::IllConditioned);
            }
            let Some(x) = l2.cholesky().map(|c| c.solve(&r2)) else {
                return fallback(obs, &n0, p, NormalStatus::IllConditioned);
            };
            basis * x
        } else {
            let Some(b) = lhs.cholesky().map(|c| c.solve(&rhs)) else {
                return fallback(obs, &n0, p, NormalStatus::IllConditioned);
            };
            b
        };
        let Some(n_new) = unit(&b) else {
            return fallback(obs, &n0, p, NormalStatus::Rejected);
        };
        let s_new = b.norm();
        if n_new.dot(&n0) < cos_max || s_new.is_nan() || s_new <= 0.0 {
            return fallback(obs, &n0, p, NormalStatus::Rejected);
        }
        // Objective at the new b (with the weights used), relative to rho^2.
        let mut data = 0.0;
        for &k in &sc.sel {
            let o = &obs[k];
            let e = o.y - sc.fac[k] * b.dot(&o.l);
            data += o.w * sc.rw[k] * e * e;
        }
        cost = (data / wsum + lp * (b - n0 * s).norm_squared() + ls * (b - ns * s).norm_squared())
            / (s_new * s_new);
        let moved = n_new.dot(&n).clamp(-1.0, 1.0).acos();
        n = n_new;
        s = s_new;
        if moved < 1e-9 && it > 0 {
            break;
        }
    }
    let Some(kd) = kd_for(obs, Some(&sc.rw), &n, p.min_cos_i, p.fresnel_ior) else {
        return fallback(obs, &n0, p, NormalStatus::TooFewObservations);
    };
    TexelState {
        normal: n,
        rho: s,
        kd,
        status: NormalStatus::Refined,
        cost,
        irls: iters,
    }
}

/// The tangent direction in which a texel's normal may move when
/// [`NormalParams::fix_weak_direction`] is set: perpendicular to the mesh normal `n0` and to the
/// direction `a` along which the selected light directions vary least (smallest eigenvalue of
/// their weighted covariance). `None` when `a` is (nearly) the normal itself, so no tangent
/// direction is singled out.
fn free_tangent(obs: &[Obs], sel: &[usize], rw: &[f64], n0: &Vector3<f64>) -> Option<Vector3<f64>> {
    let (mut mean, mut wsum) = (Vector3::zeros(), 0.0);
    for &k in sel {
        let w = obs[k].w * rw[k];
        mean += obs[k].l * w;
        wsum += w;
    }
    if wsum <= 0.0 || !wsum.is_finite() {
        return None;
    }
    mean /= wsum;
    let mut cov = Matrix3::zeros();
    for &k in sel {
        let d = obs[k].l - mean;
        cov += d * d.transpose() * (obs[k].w * rw[k]);
    }
    let eig = SymmetricEigen::new(cov / wsum);
    let i = eig.eigenvalues.imin();
    let axis: Vector3<f64> = eig.eigenvectors.column(i).into_owned();
    let u = n0.cross(&axis);
    if u.norm() < 0.1 {
        return None;
    }
    unit(&u)
}

/// Smoothness target of texel `t`: its mesh normal plus the mean correction (estimate minus
/// mesh normal) of its refined neighbours, normalised. Smoothing the correction rather than the
/// normal keeps the mesh's own curvature out of the term: with exact mesh normals the target is
/// the texel's mesh normal.
fn smooth_target(inp: &NormalInput, states: &[TexelState], t: usize) -> Option<Vector3<f64>> {
    let n0 = unit(&inp.normals[t])?;
    let mut acc = Vector3::zeros();
    let mut k = 0usize;
    for &u in inp.graph.of(t) {
        let u = u as usize;
        let st = &states[u];
        if st.status == NormalStatus::Refined {
            if let Some(m) = unit(&inp.normals[u]) {
                acc += st.normal - m;
                k += 1;
            }
        }
    }
    if k == 0 {
        return None;
    }
    unit(&(n0 + acc / k as f64))
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let k = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1;
    sorted[k]
}

/// Estimates a normal and `K_d` per texel (see the module documentation). Deterministic for
/// any thread count. Errors only on inconsistent input sizes or a malformed graph.
pub fn estimate_normals(
    input: &NormalInput,
    params: &NormalParams,
) -> Result<(NormalEstimate, NormalReport), FitError> {
    input.validate()?;
    Ok(estimate_normals_from(input, Views::All, params))
}

/// [`estimate_normals`] from the observations of `views` only; `input` is valid.
pub(crate) fn estimate_normals_from(
    input: &NormalInput,
    views: Views,
    params: &NormalParams,
) -> (NormalEstimate, NormalReport) {
    let n = input.n_texels();
    let p = params;
    let mut states: Vec<TexelState> = (0..n)
        .into_par_iter()
        .map_init(Scratch::default, |sc, t| {
            solve_texel(input, views, t, None, None, p, sc)
        })
        .collect();
    let mut irls: u64 = states.iter().map(|s| u64::from(s.irls)).sum();
    let mut rounds = 1u32;
    let mut last_change = 0.0f64;
    let any_refined = states.iter().any(|s| s.status == NormalStatus::Refined);
    let mut stop = if any_refined {
        NormalStop::MaxRounds
    } else {
        NormalStop::NothingRefined
    };
    if any_refined && p.smooth_weight > 0.0 {
        while rounds < p.rounds.max(1) {
            let prev = &states;
            let next: Vec<TexelState> = (0..n)
                .into_par_iter()
                .map_init(Scratch::default, |sc, t| {
                    let st = &prev[t];
                    if st.status == NormalStatus::Unobserved {
                        return *st;
                    }
                    let start = (st.status == NormalStatus::Refined).then_some((st.normal, st.rho));
                    solve_texel(input, views, t, start, smooth_target(input, prev, t), p, sc)
                })
                .collect();
            last_change = next
                .iter()
                .zip(prev)
                .filter(|(a, b)| {
                    a.status == NormalStatus::Refined && b.status == NormalStatus::Refined
                })
                .map(|(a, b)| a.normal.dot(&b.normal).clamp(-1.0, 1.0).acos().to_degrees())
                .fold(0.0, f64::max);
            irls += next.iter().map(|s| u64::from(s.irls)).sum::<u64>();
            rounds += 1;
            let flips = next
                .iter()
                .zip(prev)
                .filter(|(a, b)| a.status != b.status)
                .count();
            states = next;
            if last_change <= p.tol_deg && flips == 0 {
                stop = NormalStop::Converged;
                break;
            }
        }
    } else if any_refined {
        stop = NormalStop::Converged;
    }

    // K_d of unobserved texels from observed neighbours over the graph.
    let mut kd: Vec<[f64; 3]> = states.iter().map(|s| s.kd).collect();
    let known: Vec<bool> = states
        .iter()
        .map(|s| s.status != NormalStatus::Unobserved)
        .collect();
    fill(&input.graph, input.positions, &known, &mut kd);
    let clean = |x: f64| {
        if x.is_finite() {
            x.clamp(0.0, f32::MAX as f64) as f32
        } else {
            0.0
        }
    };
    let est = NormalEstimate {
        normals: states.iter().map(|s| s.normal).collect(),
        kd: kd.iter().map(|k| k.map(clean)).collect(),
        status: states.iter().map(|s| s.status).collect(),
    };
    let count = |x: NormalStatus| est.status.iter().filter(|&&s| s == x).count();
    let refined = count(NormalStatus::Refined);
    let (ill, few, rej, unobs) = (
        count(NormalStatus::IllConditioned),
        count(NormalStatus::TooFewObservations),
        count(NormalStatus::Rejected),
        count(NormalStatus::Unobserved),
    );
    let mut dev: Vec<f64> = (0..n)
        .filter(|&t| est.status[t] == NormalStatus::Refined)
        .filter_map(|t| {
            unit(&input.normals[t])
                .map(|m| m.dot(&est.normals[t]).clamp(-1.0, 1.0).acos().to_degrees())
        })
        .collect();
    dev.sort_by(f64::total_cmp);
    let costs: Vec<f64> = states
        .iter()
        .filter(|s| s.status == NormalStatus::Refined)
        .map(|s| s.cost)
        .collect();
    let frac = |k: usize| if n == 0 { 0.0 } else { k as f64 / n as f64 };
    let report = NormalReport {
        n_texels: n,
        n_views: input.n_views(),
        rounds,
        irls_iterations: irls,
        cost: if costs.is_empty() {
            0.0
        } else {
            costs.iter().sum::<f64>() / costs.len() as f64
        },
        last_change_deg: last_change,
        refined,
        fallback: ill + few + rej,
        ill_conditioned: ill,
        too_few: few,
        rejected: rej,
        unobserved: unobs,
        fraction_refined: frac(refined),
        fraction_fallback: frac(ill + few + rej),
        deviation_median_deg: percentile(&dev, 0.5),
        deviation_p90_deg: percentile(&dev, 0.9),
        stop: Some(stop),
    };
    (est, report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use wavetex_geometry::Light;

    #[test]
    fn layouts_index_the_same_entry() {
        let (nt, nv) = (5, 3);
        let mut seen_t = vec![false; nt * nv];
        let mut seen_v = vec![false; nt * nv];
        for t in 0..nt {
            for v in 0..nv {
                seen_t[Layout::TexelMajor.index(t, v, nt, nv)] = true;
                seen_v[Layout::ViewMajor.index(t, v, nt, nv)] = true;
            }
        }
        assert!(seen_t.iter().all(|&x| x) && seen_v.iter().all(|&x| x));
        assert_eq!(Layout::TexelMajor.index(1, 2, nt, nv), 5);
        assert_eq!(Layout::ViewMajor.index(1, 2, nt, nv), 11);
    }

    #[test]
    fn lengths_are_checked_and_named() {
        let pos = [Point3::origin(); 2];
        let nrm = [Vector3::z(); 2];
        let views = [ViewCondition {
            camera_center: Point3::new(0.0, 0.0, 3.0),
            light: Light::Point {
                position: Point3::new(0.0, 1.0, 3.0),
                intensity: [1.0; 3],
            },
        }];
        let offsets = [0u32, 0, 0];
        let inp = NormalInput {
            positions: &pos,
            normals: &nrm,
            views: &views,
            diffuse: &[[0.1; 3]; 2],
            weight: &[1.0; 3],
            lit: &[true; 2],
            layout: Layout::TexelMajor,
            graph: TexelGraph {
                offsets: &offsets,
                neighbors: &[],
            },
        };
        let err = estimate_normals(&inp, &NormalParams::default()).unwrap_err();
        assert!(err.to_string().contains("`weight`"), "{err}");
    }
}
