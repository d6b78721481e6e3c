//! `wavetex build`: a capture in, the bytes of a `.wtex` model out.
//!
//! Stages: mesh coding (everything downstream uses the decoded, quantized mesh, exactly as the
//! decoder will) -> unwrapping onto the atlas -> cast shadows -> (`--separation color|multiview`:
//! diffuse and specular re-split from the unfiltered views, [`crate::separation`]) ->
//! reflectance fit -> parameter coding (the residual is taken against the DECODED parameters) ->
//! residual per texel-view -> unobserved texel-views filled along the view axis (they are never
//! displayed, so they are made as cheap to code as possible: the fill interpolates between the
//! texel's observed views) ->
//! residual coding -> container. The bytes are then decoded into a [`Model`] so that every figure
//! the build reports is a figure of what a user's decoder gets.

use std::collections::BTreeMap;

use rayon::prelude::*;
use serde::Serialize;
use serde_json::json;
use wavetex_capture::solve::SolveParams;
use wavetex_capture::spec::SeparationKind;
use wavetex_capture::unwrap::{unwrap_mesh_with, UnwrapParams, Unwrapped};
use wavetex_capture::Capture;
use wavetex_capture::ViewOperators;
use wavetex_codec::container::Container;
use wavetex_codec::mesh::{encode_mesh, MeshParams};
use wavetex_geometry::AtlasParams;
use wavetex_reflectance::{
    fit, FitInput, FitParams, FitReport, Layout as ObsLayout, NormalInput, NormalParams,
    TexelGraph, ViewCondition,
};
use wavetex_render::Condition;

use crate::backproject::{back_project_round, BackProjectInput, BackProjectReport};
use crate::display::{reference_texels, to_display, ResidualDomain, Shadows};
use crate::model::{
    format_for, lit_mask, mesh_from_decoded, model_texels, tags, Layout, Meta, Model, ResidualMode,
};
use crate::normalmap::{shading_normals, NormalStage, StageNormals};
pub use crate::normalmap::{BakeParams, NormalSource, NormalsReport};
use crate::progress::{Progress, Stages};
use crate::refine::{auto_refine, refined_mesh};
pub use crate::refine::{MeshRefine, RefineChoice};
use crate::residual::{encode_residual, ResidualParams, ResidualStats, TexelViews};
use crate::sections::{
    decode_conditions, decode_params, encode_atlas, encode_atlas_classes, encode_conditions,
    encode_params, ParamSteps,
};
use crate::separation::{
    correct_linear, separate, LinearInput, Separated, Separation, SeparationInput, SeparationParams,
};
use crate::specstep::{specular_factor, SpecularStep, SpecularStepChoice};
use crate::surface::{
    decode_params_surface, encode_params_surface, encode_surface_observed, surface_weights,
    SurfaceParams,
};
use crate::Error;

/// Options of [`build`]; `Default` gives the command line's defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct BuildParams {
    /// Percentage of residual coefficients to keep (`--keep`).
    pub keep: f64,
    /// Wavelet (`--wavelet`).
    pub wavelet: String,
    /// Force one patch size (`--patch-size`).
    pub patch_size: Option<u32>,
    /// Target atlas density (texels per pixel of each triangle's largest footprint).
    pub texels_per_pixel: f64,
    /// Which residual to code.
    pub residual: ResidualMode,
    /// Quantizer step relative to the selection threshold.
    pub step_ratio: f64,
    /// Bits per mesh coordinate (`None`: the fewest that keep the quantization under a quarter
    /// of a pixel in every view).
    pub mesh_bits: Option<u8>,
    /// Parameter-map quantizer steps (`None`: tied to `keep`, the specular ones as
    /// [`BuildParams::specular_step`] says).
    pub param_steps: Option<ParamSteps>,
    /// The `K_s` and `sigma` steps' factor over those tied to `keep` (`--specular-step`;
    /// [`crate::specstep`]); ignored when [`BuildParams::param_steps`] is given.
    pub specular_step: SpecularStep,
    /// Reflectance fitting options.
    pub fit: FitParams,
    /// Shadow map resolution for the cast-shadow test.
    pub shadow_resolution: u32,
    /// Rounds of neighbour averaging of `K_s` and `sigma` over the surface after fitting.
    pub specular_smoothing: u32,
    /// Least-squares unwrapping settings (conjugate-gradient iterations, Tikhonov weight).
    pub unwrap_solve: SolveParams,
    /// Transform layout of the residual and the parameter maps (`--layout`).
    pub layout: Layout,
    /// Grid bits per axis of the surface transform's octree ([`Layout::Surface`]).
    pub surface_grid_bits: u32,
    /// Code the parameter and normal maps with the predictive RAHT
    /// ([`crate::surface::MapParams::predictive`]; `--no-map-prediction` turns it off).
    pub map_prediction: bool,
    /// Units the residual is coded in ([`crate::display`]; `--residual-domain`). Only the
    /// unfiltered residual has a display domain: with [`ResidualMode::Separate`] the residual
    /// stays linear.
    pub residual_domain: ResidualDomain,
    /// Pedestal of the display domain ([`crate::display::to_display`]), linear units in [0, 1].
    pub display_pedestal: f32,
    /// Take the residual against a re-solve of each view pulled toward the decoded model
    /// ([`model_prior_residual`]) instead of against the plain unwrapping.
    pub residual_prior: bool,
    /// Solver of that re-solve (its pull `lambda` is toward the model).
    pub residual_solve: SolveParams,
    /// Before the surface layout codes the parameter maps, give texels whose specular fit is too
    /// weak to code (`K_s` luma below its quantizer step) the mean `sigma` of the others
    /// ([`flatten_weak_sigma`]).
    pub flatten_weak_sigma: bool,
    /// Rounding offset of the residual quantizer in the surface layout
    /// ([`SurfaceParams::rounding`]).
    pub residual_rounding: f32,
    /// Lagrange multiplier of the surface layout's rate-distortion optimized quantization of the
    /// residual ([`SurfaceParams::rdo_lambda`]; 0: keep the `keep`% largest coefficients).
    pub rdo_lambda: f64,
    /// Passes of the surface layout's refill of unobserved texel-views before the residual is
    /// coded ([`SurfaceParams::fill_passes`]; 0: the linear fill along the views alone).
    pub fill_passes: usize,
    /// Unobserved texel-views within this many views of an observed one keep the linear fill
    /// ([`refill_kept`]).
    pub fill_reach: usize,
    /// Where the shading normals come from (`--normals`).
    pub normals: NormalSource,
    /// Whether the decoded mesh is refined (`--mesh-refine`, [`crate::refine`]).
    pub mesh_refine: MeshRefine,
    /// Quantizer step of the normal map's slopes ([`crate::surface::normal_slopes`]; 0.02 is
    /// about 1.1 degrees), for the maps of [`NormalSource::Photometric`] and
    /// [`NormalSource::Baked`]; `None` ties it to `keep` as the parameter maps' steps are
    /// ([`BuildParams::effective_normal_step`]).
    pub normal_step: Option<f32>,
    /// Settings of the photometric normal estimate (default [`NormalParams::constrained`]).
    pub normal_estimate: NormalParams,
    /// Settings of baking normals from a finer mesh.
    pub normal_bake: BakeParams,
    /// Normals refined from the highlights on the fitted lobes, then the model refitted
    /// ([`wavetex_reflectance::highlights`]); `None`: not refined.
    pub highlight_normals: Option<wavetex_reflectance::HighlightParams>,
    /// How diffuse and specular are separated (`--separation`; [`crate::separation`]); `None`
    /// follows the capture's kind (circular or linear; a capture of kind `none` must choose
    /// color or multiview).
    pub separation: Option<Separation>,
    /// Settings of the unfiltered-only separations.
    pub separation_params: SeparationParams,
    /// Rounds of back-projection of the diffuse observations toward the fitted model, each
    /// followed by a refit ([`crate::backproject`]); `None`:
    /// [`crate::backproject::DEFAULT_ROUNDS`] in the surface layout, none in the paper's
    /// patch layout. Only the circular polarizers' separation has diffuse photographs to
    /// re-solve; the others run no round.
    pub back_projection: Option<usize>,
}

/// The normal map's step at keep 2 when [`BuildParams::normal_step`] is `None`; other keeps
/// scale it by [`ParamSteps::keep_factor`]. Measured on spot-36-coarse with
/// `--normals photometric` (docs/RESULTS.md, "Photometric normals across the lights' arc"): a
/// fixed 0.08 cost 2.5-3 KB more than the mesh normals at input RMSE 5-6, where the residual is
/// small; tied to keep, within 1.6% of the mesh normals' bytes there and fewer from RMSE 4 down.
pub const NORMAL_STEP_AT_KEEP_2: f32 = 0.08;

/// The normal map's step is no coarser than this (slope units; about 9 degrees), whatever the
/// keep: [`NORMAL_STEP_AT_KEEP_2`] scaled by [`ParamSteps::keep_factor`] reaches it at keep
/// 0.5 (0.36 at keep 0.1). Measured with the normals refined from the highlights
/// (docs/RESULTS.md, "Normals refined from the highlights"), bytes at equal input RMSE against
/// the uncapped step: spot-36-coarse -3.6% at RMSE 5.0 (relit 6.87 -> 6.62),
/// blob-256-60-mf1500 -5% at 2.1 and -2.3% at 1.9, bumpy-128-36-mf600 +0.7-1% at 8.1-6.9
/// (relit equal or better).
pub const NORMAL_STEP_MAX: f32 = 0.16;

impl BuildParams {
    /// The normal map's quantizer step: [`BuildParams::normal_step`], or
    /// [`NORMAL_STEP_AT_KEEP_2`] scaled like the parameter maps' steps, at most
    /// [`NORMAL_STEP_MAX`].
    pub fn effective_normal_step(&self) -> f32 {
        self.normal_step.unwrap_or_else(|| {
            (NORMAL_STEP_AT_KEEP_2 * ParamSteps::keep_factor(self.keep)).min(NORMAL_STEP_MAX)
        })
    }

    /// Rounds of back-projection: [`BuildParams::back_projection`], or its layout's default.
    pub fn effective_back_projection(&self) -> usize {
        self.back_projection.unwrap_or(match self.layout {
            Layout::Surface => crate::backproject::DEFAULT_ROUNDS,
            Layout::Patches => 0,
        })
    }
}

impl Default for BuildParams {
    fn default() -> Self {
        Self {
            keep: 2.0,
            wavelet: "db4".into(),
            patch_size: None,
            texels_per_pixel: wavetex_capture::unwrap::DEFAULT_TEXELS_PER_PIXEL,
            residual: ResidualMode::Unfiltered,
            step_ratio: 1.0,
            mesh_bits: None,
            param_steps: None,
            specular_step: SpecularStep::Auto,
            fit: FitParams::default(),
            shadow_resolution: 1024,
            specular_smoothing: 0,
            unwrap_solve: SolveParams::default(),
            layout: Layout::Surface,
            surface_grid_bits: SurfaceParams::default().grid_bits,
            map_prediction: true,
            residual_domain: ResidualDomain::Srgb,
            display_pedestal: DEFAULT_DISPLAY_PEDESTAL,
            residual_prior: true,
            residual_solve: SolveParams::default(),
            residual_rounding: SurfaceParams::default().rounding,
            rdo_lambda: SurfaceParams::default().rdo_lambda,
            fill_passes: SurfaceParams::default().fill_passes,
            fill_reach: 3,
            flatten_weak_sigma: true,
            normals: NormalSource::default(),
            mesh_refine: MeshRefine::default(),
            normal_step: None,
            normal_estimate: NormalParams::constrained(),
            normal_bake: BakeParams::default(),
            highlight_normals: Some(wavetex_reflectance::HighlightParams::default()),
            separation: None,
            separation_params: SeparationParams::default(),
            back_projection: None,
        }
    }
}

impl BuildParams {
    /// The parameter and normal maps' transform settings.
    pub fn map_params(&self) -> crate::surface::MapParams {
        crate::surface::MapParams {
            grid_bits: self.surface_grid_bits,
            predictive: self.map_prediction,
        }
    }
}

/// Figures of one build.
#[derive(Debug, Clone, Serialize)]
pub struct BuildReport {
    /// Bytes per section, in file order.
    pub sections: Vec<(String, usize)>,
    /// File size.
    pub bytes: usize,
    /// Raw 8-bit unfiltered images: views x width x height x 3.
    pub raw_bytes: usize,
    /// `raw_bytes / bytes`.
    pub ratio: f64,
    /// Bits of the residual section per kept coefficient.
    pub bits_per_coefficient: f64,
    /// Residual coding figures.
    pub residual: ResidualStats,
    /// Reflectance fit report.
    pub fit: FitReport,
    /// The normal stage ([`NormalSource::Photometric`], [`NormalSource::Baked`]).
    pub normals: Option<NormalsReport>,
    /// The back-projection of the diffuse observations ([`crate::backproject`]).
    pub back_projection: BackProjectReport,
    /// Levels the decoded mesh was refined by ([`crate::refine`]).
    pub mesh_refine: u32,
    /// What [`MeshRefine::Auto`] measured (absent for the other choices).
    pub mesh_refine_auto: Option<RefineChoice>,
    /// How [`SpecularStep::Auto`] set the specular steps' factor.
    pub specular_step_auto: Option<SpecularStepChoice>,
    /// Texels of the atlas.
    pub texels: usize,
    /// The views' operators built and reused since the setup was made
    /// ([`Setup::operators`]).
    pub view_operators: ViewOperatorCounts,
    /// Seconds per stage.
    pub seconds: BTreeMap<String, f64>,
}

/// How often the views' operators ([`wavetex_capture::ViewOperators`]) were built and reused.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct ViewOperatorCounts {
    /// Operators built (rasterized and made into a matrix).
    pub built: u64,
    /// Solves that took a kept operator.
    pub reused: u64,
}

/// What the encoder knew, for measuring the decoded model against it.
#[derive(Debug, Clone)]
pub struct EncoderSide {
    /// Unwrapped diffuse observations per texel-view.
    pub diffuse: TexelViews,
    /// Unwrapped specular observations per texel-view.
    pub specular: TexelViews,
    /// Observation weights `[view * n_texels + texel]` (0 = unobserved).
    pub weight: Vec<f32>,
    /// Residual components as coded (before filling).
    pub residual: Vec<TexelViews>,
    /// The fitted parameters, before they were coded.
    pub fitted: wavetex_reflectance::Parameters,
    /// The captured conditions, as the encoder used them (full precision).
    pub conditions: Vec<Condition>,
    /// Cast-shadow test per texel-view `[view * n_texels + texel]` (true = lit).
    pub lit: Vec<bool>,
}

/// The result of [`build`].
#[derive(Debug)]
pub struct Built {
    /// The `.wtex` bytes.
    pub bytes: Vec<u8>,
    /// The bytes, decoded.
    pub model: Model,
    /// Figures.
    pub report: BuildReport,
    /// The encoder's observations and residuals.
    pub encoder: EncoderSide,
}

/// The result of [`build_file`]: [`Built`] without the encoder's side.
#[derive(Debug)]
pub struct BuiltFile {
    /// The `.wtex` bytes.
    pub bytes: Vec<u8>,
    /// The bytes, decoded.
    pub model: Model,
    /// Figures.
    pub report: BuildReport,
}

impl From<Built> for BuiltFile {
    fn from(b: Built) -> Self {
        BuiltFile {
            bytes: b.bytes,
            model: b.model,
            report: b.report,
        }
    }
}

/// Fills the unobserved entries of each texel's sequence by linear interpolation between its
/// nearest observed views (circularly when `circular`: a full turntable turn), or zero when the
/// texel is never observed.
pub fn fill_unobserved(values: &mut TexelViews, weight: &[f32], circular: bool) {
    let (nv, nt) = (values.n_views, values.n_texels);
    let cols: Vec<Vec<[f32; 3]>> = (0..nt)
        .into_par_iter()
        .map(|t| {
            let obs: Vec<usize> = (0..nv).filter(|&v| weight[v * nt + t] > 0.0).collect();
            let mut col: Vec<[f32; 3]> = (0..nv).map(|v| values.data[v * nt + t]).collect();
            if obs.is_empty() {
                return vec![[0.0; 3]; nv];
            }
            for v in 0..nv {
                if weight[v * nt + t] > 0.0 {
                    continue;
                }
                // Previous and next observed views.
                let next = obs.iter().copied().find(|&o| o > v);
                let prev = obs.iter().rev().copied().find(|&o| o < v);
                let (first, last) = (obs[0], obs[obs.len() - 1]);
                let (p, n, dp, dn) = match (prev, next) {
                    (Some(p), Some(n)) => (p, n, v - p, n - v),
                    (None, Some(n)) if circular => (last, n, v + nv - last, n - v),
                    (Some(p), None) if circular => (p, first, v - p, first + nv - v),
                    (Some(p), None) => (p, p, 1, 1),
                    (None, Some(n)) => (n, n, 1, 1),
                    (None, None) => (first, first, 1, 1),
                };
                let wn = dp as f32 / (dp + dn) as f32;
                let (a, b) = (values.data[p * nt + t], values.data[n * nt + t]);
                col[v] = std::array::from_fn(|c| a[c] * (1.0 - wn) + b[c] * wn);
            }
            col
        })
        .collect();
    for (t, col) in cols.into_iter().enumerate() {
        for (v, x) in col.into_iter().enumerate() {
            values.data[v * nt + t] = x;
        }
    }
}

/// The texel-views whose residual the surface coder must keep
/// ([`crate::surface::encode_surface_observed`]): the observed ones (`weight` above 0,
/// `[view * n_texels + texel]`) and the unobserved ones within `reach` views of an observed view
/// of the same texel (around the turn when `circular`). A renderer between two captured views
/// interpolates their residuals, so near the end of a texel's run of observed views the filled
/// value is what a novel view sees: those keep the linear fill, only deeper gaps are refilled.
/// Measured (docs/RESULTS.md, "Unobserved texel-views refilled by projection"): with `reach` 0
/// the novel views of a self-occluding torus lost 0.1-0.2 RMSE at equal bytes, with 2 up to
/// 0.07; 3 is the default ([`BuildParams::fill_reach`]).
pub fn refill_kept(weight: &[f32], n_views: usize, reach: usize, circular: bool) -> Vec<bool> {
    let nt = weight.len() / n_views.max(1);
    let mut kept: Vec<bool> = weight.iter().map(|&w| w > 0.0).collect();
    kept.par_chunks_mut(nt.max(1))
        .enumerate()
        .for_each(|(v, row)| {
            for (t, k) in row.iter_mut().enumerate() {
                if *k {
                    continue;
                }
                let seen = |u: usize| weight[u * nt + t] > 0.0;
                *k = (1..=reach).any(|d| {
                    let (after, before) = if circular {
                        let d = d % n_views;
                        (Some((v + d) % n_views), Some((v + n_views - d) % n_views))
                    } else {
                        (Some(v + d).filter(|&u| u < n_views), v.checked_sub(d))
                    };
                    after.is_some_and(seen) || before.is_some_and(seen)
                });
            }
        });
    kept
}

/// Bits per coordinate so that one quantization step of the mesh's bounding box projects to at
/// most a quarter pixel in every view (between 8 and 16).
pub fn auto_mesh_bits(capture: &Capture) -> u8 {
    let (center, radius) = capture.mesh.bounding_sphere();
    let mut px: f64 = 1.0;
    for v in &capture.views {
        let c = v.camera.world_to_camera * center;
        if c.z > radius {
            // Box extent (<= 2 r per axis) in pixels at the nearest depth.
            px = px.max(2.0 * radius * v.camera.fx.max(v.camera.fy) / (c.z - radius));
        }
    }
    (px / 0.25).log2().ceil().clamp(8.0, 16.0) as u8
}

/// Sets `sigma` of every texel whose `K_s` luma is below `ks_step` (a lobe the parameter coder
/// would round to about nothing) to the `K_s`-weighted mean `sigma` of the other texels. A weak
/// lobe's width is barely constrained by the photographs: its per-texel fit is noise that costs
/// parameter bits, and its sharp spikes where `K_s` is small but not zero are what the residual
/// then has to cancel in every view. Measured on spot-36 (`docs/RESULTS.md`): PARM 19.2 -> 14.3
/// KB at keep 0.35 with the input views at 4.63 -> 4.37; the model alone is worse (6.12 -> 6.57)
/// and relit views at the same file are equal at low rates but 0.25-0.3 worse from about 45 KB
/// (setting those texels' `K_s` to zero as well measured the same).
pub fn flatten_weak_sigma(p: &mut wavetex_reflectance::Parameters, ks_step: f32) {
    let luma = |c: &[f32; 3]| (c[0] + c[1] + c[2]) / 3.0;
    let (mut sw, mut ss) = (0.0f64, 0.0f64);
    for (ks, &sg) in p.ks.iter().zip(&p.sigma) {
        let l = luma(ks);
        if l >= ks_step {
            sw += f64::from(l);
            ss += f64::from(l) * f64::from(sg);
        }
    }
    if sw <= 0.0 {
        return;
    }
    let mean = (ss / sw) as f32;
    for (ks, sg) in p.ks.iter().zip(p.sigma.iter_mut()) {
        if luma(ks) < ks_step {
            *sg = mean;
        }
    }
}

/// `rounds` rounds of averaging `K_s` and `sigma` with their surface neighbours (Jacobi: each
/// round reads the previous round's values only, so the result is order-independent). Off by
/// default: on spot-36 it saved under 2 KB and cost 0.3-0.8 RMSE (`docs/RESULTS.md`).
pub fn smooth_specular(
    p: &mut wavetex_reflectance::Parameters,
    graph: &wavetex_geometry::TexelGraph,
    rounds: u32,
) {
    let n = p.sigma.len();
    for _ in 0..rounds {
        let next: Vec<([f32; 3], f32)> = (0..n)
            .into_par_iter()
            .map(|t| {
                let nb = graph.neighbors_of(t);
                let mut ks = p.ks[t];
                let mut sg = p.sigma[t];
                for &j in nb {
                    let j = j as usize;
                    for (a, b) in ks.iter_mut().zip(p.ks[j]) {
                        *a += b;
                    }
                    sg += p.sigma[j];
                }
                let k = 1.0 / (1 + nb.len()) as f32;
                (ks.map(|x| x * k), sg * k)
            })
            .collect();
        for (t, (ks, sg)) in next.into_iter().enumerate() {
            p.ks[t] = ks;
            p.sigma[t] = sg;
        }
    }
}

/// Whether the views form a full turntable turn: every view has an angle and no gap between
/// neighbouring angles (around the circle) exceeds twice the typical step. Then a texel's
/// sequence is periodic and unobserved views are filled across the wrap.
pub(crate) fn is_full_turn(capture: &Capture) -> bool {
    let mut a: Vec<f64> = match capture
        .views
        .iter()
        .map(|v| v.turntable_deg.map(|d| d.rem_euclid(360.0)))
        .collect()
    {
        Some(a) => a,
        None => return false,
    };
    if a.len() < 3 {
        return false;
    }
    a.sort_by(f64::total_cmp);
    let mut gaps: Vec<f64> = a.windows(2).map(|w| w[1] - w[0]).collect();
    gaps.push(a[0] + 360.0 - a[a.len() - 1]);
    let mut sorted = gaps.clone();
    sorted.sort_by(f64::total_cmp);
    let typical = sorted[sorted.len() / 2];
    typical > 0.0 && gaps.iter().all(|&g| g <= 2.0 * typical + 1e-9)
}

/// Stage 1: codes the mesh with `position_bits` and returns the bytes and the mesh as the
/// decoder will see it (everything downstream uses that one).
pub fn code_mesh(
    mesh: &wavetex_geometry::Mesh,
    position_bits: u8,
) -> Result<(Vec<u8>, wavetex_geometry::Mesh), Error> {
    let pos: Vec<[f32; 3]> = mesh
        .positions
        .iter()
        .map(|p| [p.x as f32, p.y as f32, p.z as f32])
        .collect();
    let enc = encode_mesh(&pos, &mesh.triangles, &MeshParams { position_bits })?;
    Ok((enc.bytes, mesh_from_decoded(&enc.mesh)?))
}

/// The mesh a model of `capture` is built on: the MESH section, the decoded mesh refined as
/// `params.mesh_refine` decides ([`crate::refine`]), the levels and what auto measured.
#[derive(Debug, Clone)]
pub struct ModelMesh {
    /// The MESH section.
    pub bytes: Vec<u8>,
    /// The mesh as the decoder will see it.
    pub mesh: wavetex_geometry::Mesh,
    /// Levels of refinement (`Meta::mesh_refine`).
    pub refine: u32,
    /// What [`MeshRefine::Auto`] measured.
    pub refine_auto: Option<RefineChoice>,
}

/// Stage 1 with the refinement: [`code_mesh`] with `position_bits`, then [`crate::refine`]'s
/// choice. `Setup::new` and `capture check` (its texel count) both use it.
pub fn model_mesh(
    capture: &Capture,
    params: &BuildParams,
    position_bits: u8,
) -> Result<ModelMesh, Error> {
    let (bytes, coarse) = code_mesh(&capture.mesh, position_bits)?;
    let (mesh, refine, refine_auto) = match params.mesh_refine {
        MeshRefine::None => (coarse, 0, None),
        MeshRefine::Pn => (refined_mesh(&coarse, 1)?, 1, None),
        MeshRefine::Auto => {
            let refined = refined_mesh(&coarse, 1)?;
            let choice = auto_refine(capture, &coarse, &refined)?;
            if choice.refined {
                (refined, 1, Some(choice))
            } else {
                (coarse, 0, Some(choice))
            }
        }
    };
    Ok(ModelMesh {
        bytes,
        mesh,
        refine,
        refine_auto,
    })
}

/// The residual of both components per texel-view: the unwrapped diffuse and specular
/// observations minus the model's shading under the decoded parameters `decoded` (per view
/// `conds[v]`, cast shadows `lit`), zero where a texel-view is unobserved. `progress` advances
/// once per view.
#[allow(clippy::too_many_arguments)]
pub fn residual_components(
    atlas: &wavetex_geometry::Atlas,
    decoded: &wavetex_reflectance::Parameters,
    conds: &[Condition],
    lit: &[bool],
    diffuse: &TexelViews,
    specular: &TexelViews,
    weight: &[f32],
    progress: &dyn Progress,
) -> (TexelViews, TexelViews) {
    let (nv, nt) = (diffuse.n_views, atlas.texel_count);
    type Pair = (Vec<[f32; 3]>, Vec<[f32; 3]>);
    let per_view: Vec<Pair> = (0..nv)
        .into_par_iter()
        .map(|v| {
            let (md, ms) = model_texels(atlas, decoded, &conds[v], &lit[v * nt..(v + 1) * nt]);
            let (d, s) = (diffuse.view(v), specular.view(v));
            let rd = (0..nt)
                .map(|t| std::array::from_fn(|c| d[t][c] - md[t][c]))
                .collect();
            let rs = (0..nt)
                .map(|t| std::array::from_fn(|c| s[t][c] - ms[t][c]))
                .collect();
            progress.advance(1);
            (rd, rs)
        })
        .collect();
    let mut rd = TexelViews::zeros(nv, nt);
    let mut rs = TexelViews::zeros(nv, nt);
    for (v, (a, b)) in per_view.into_iter().enumerate() {
        rd.data[v * nt..(v + 1) * nt].copy_from_slice(&a);
        rs.data[v * nt..(v + 1) * nt].copy_from_slice(&b);
    }
    // Unobserved texel-views carry no residual.
    for (i, &w) in weight.iter().enumerate() {
        if w <= 0.0 {
            rd.data[i] = [0.0; 3];
            rs.data[i] = [0.0; 3];
        }
    }
    (rd, rs)
}

/// What [`model_prior_residual`] needs: the capture, the decoder's mesh, atlas and parameter
/// maps, the captured conditions with their cast-shadow masks, the texel-view weights and the
/// unwrapping settings.
pub struct ModelPrior<'a> {
    /// The capture.
    pub capture: &'a Capture,
    /// The mesh as the decoder sees it.
    pub mesh: &'a wavetex_geometry::Mesh,
    /// The atlas.
    pub atlas: &'a wavetex_geometry::Atlas,
    /// Decoded parameter maps.
    pub decoded: &'a wavetex_reflectance::Parameters,
    /// Per view its condition.
    pub conds: &'a [Condition],
    /// Cast-shadow test per texel-view `[view * n_texels + texel]`.
    pub lit: &'a [bool],
    /// Weight per texel-view (0: unobserved).
    pub weight: &'a [f32],
    /// Unwrapping settings (the solver's iterations and pull).
    pub unwrap: &'a UnwrapParams,
    /// The views' operators kept so far ([`Setup::operators`]).
    pub operators: &'a ViewOperators,
}

/// The residual per view as the least-energy correction of the decoded model that reproduces
/// the view ([`wavetex_capture::unwrap::solve_with_prior`]): components as `mode` asks (the
/// unfiltered residual, or diffuse and specular), zero where a texel-view is unobserved; for the
/// views `views` of the capture (rows in that order). `progress` advances once per view.
pub fn model_prior_residual(
    m: &ModelPrior<'_>,
    mode: ResidualMode,
    views: std::ops::Range<usize>,
    progress: &dyn Progress,
) -> Result<Vec<TexelViews>, Error> {
    let nt = m.atlas.texel_count;
    let nv = views.len();
    let separate = mode == ResidualMode::Separate;
    let mut first = TexelViews::zeros(nv, nt);
    let mut second = TexelViews::zeros(if separate { nv } else { 0 }, nt);
    // Each view's residual goes straight into its rows (the second component's rows only with
    // `separate`); collected in order, so the first error is deterministic.
    let rows = nt.max(1);
    let mut second_rows: Vec<Option<&mut [[f32; 3]]>> = if separate {
        second.data.chunks_mut(rows).map(Some).collect()
    } else {
        (0..nv).map(|_| None).collect()
    };
    let in_flight = wavetex_capture::unwrap::views_in_flight(
        m.capture,
        views.clone(),
        m.unwrap.samples_per_axis,
    );
    let done: Vec<Result<(), Error>> =
        wavetex_capture::unwrap::with_views_in_flight(in_flight, || {
            first
                .data
                .par_chunks_mut(rows)
                .zip(second_rows.par_iter_mut())
                .enumerate()
                .map(|(i, (first_row, second_row))| {
                    let v = views.start + i;
                    let (md, ms) = model_texels(
                        m.atlas,
                        m.decoded,
                        &m.conds[v],
                        &m.lit[v * nt..(v + 1) * nt],
                    );
                    let mu: Vec<[f32; 3]> = md
                        .iter()
                        .zip(&ms)
                        .map(|(a, b)| std::array::from_fn(|c| a[c] + b[c]))
                        .collect();
                    let (xd, xu) = wavetex_capture::unwrap::solve_with_prior(
                        m.capture,
                        m.mesh,
                        m.atlas,
                        v,
                        wavetex_capture::unwrap::ViewPrior {
                            diffuse: separate.then_some(md.as_slice()),
                            unfiltered: &mu,
                        },
                        m.unwrap,
                        m.operators,
                    )?;
                    let w = &m.weight[v * nt..(v + 1) * nt];
                    let observed = |t: usize| w[t] > 0.0;
                    match (xd, second_row) {
                        // Diffuse residual, and the specular one: (xu - xd) - ms = (xu - mu) - (xd - md).
                        (Some(xd), Some(second_row)) => {
                            for t in (0..nt).filter(|&t| observed(t)) {
                                let rd: [f32; 3] = std::array::from_fn(|c| xd[t][c] - md[t][c]);
                                first_row[t] = rd;
                                second_row[t] =
                                    std::array::from_fn(|c| (xu[t][c] - mu[t][c]) - rd[c]);
                            }
                        }
                        _ => {
                            for t in (0..nt).filter(|&t| observed(t)) {
                                first_row[t] = std::array::from_fn(|c| xu[t][c] - mu[t][c]);
                            }
                        }
                    }
                    progress.advance(1);
                    Ok(())
                })
                .collect()
        });
    drop(second_rows);
    for r in done {
        r?;
    }
    Ok(if separate {
        vec![first, second]
    } else {
        vec![first]
    })
}

/// Codes residual components: unobserved texel-views filled along the view axis
/// ([`fill_unobserved`]; `circular` for a full turntable turn), with a `display_reference`
/// taken to display units first ([`to_display`]; the fill then continues display values: filled
/// in linear units and then taken to display units, the fill measured 10% worse on spot-36's
/// input views at equal keep), then the wavelet coder at `params`' keep, wavelet and step ratio.
pub fn code_residual(
    atlas: &wavetex_geometry::Atlas,
    components: std::borrow::Cow<'_, [TexelViews]>,
    weight: &[f32],
    surface_weights: &[f32],
    circular: bool,
    display_reference: Option<TexelViews>,
    params: &BuildParams,
) -> Result<(Vec<u8>, ResidualStats), Error> {
    let nv = components.first().map_or(0, |c| c.n_views);
    let mut filled = components.into_owned();
    for r in &mut filled {
        if let Some(reference) = &display_reference {
            to_display(r, reference, params.display_pedestal);
        }
        fill_unobserved(r, weight, circular);
    }
    // The reference is one value per texel-view: not held through the coding's peak.
    drop(display_reference);
    let refs: Vec<&TexelViews> = filled.iter().collect();
    match params.layout {
        Layout::Patches => encode_residual(
            atlas,
            &refs,
            &ResidualParams {
                wavelet: params.wavelet.clone(),
                keep_percent: params.keep,
                step_ratio: params.step_ratio,
                ..ResidualParams::default()
            },
        ),
        Layout::Surface => encode_surface_observed(
            atlas,
            &refs,
            surface_weights,
            Some(&refill_kept(weight, nv, params.fill_reach, circular)),
            &SurfaceParams {
                wavelet: params.wavelet.clone(),
                keep_percent: params.keep,
                step_ratio: params.step_ratio,
                grid_bits: params.surface_grid_bits,
                rounding: params.residual_rounding,
                rdo_lambda: params.rdo_lambda,
                fill_passes: params.fill_passes,
                ..SurfaceParams::default()
            },
        ),
    }
}

/// The unwrapping settings a build with `params` uses.
pub fn unwrap_params(params: &BuildParams) -> UnwrapParams {
    UnwrapParams {
        atlas: AtlasParams {
            patch_size: params.patch_size,
            texels_per_pixel: params.texels_per_pixel,
            ..AtlasParams::default()
        },
        solve: params.unwrap_solve,
        ..UnwrapParams::default()
    }
}

/// The settings of the residual's re-solve toward the model ([`model_prior_residual`]).
pub fn residual_unwrap_params(params: &BuildParams) -> UnwrapParams {
    UnwrapParams {
        solve: params.residual_solve,
        ..unwrap_params(params)
    }
}

/// Default [`BuildParams::display_pedestal`]: measured on six captures (docs/RESULTS.md, "The
/// residual in display units"): 0 gains most at high rates on the path-traced captures but costs
/// at the lowest rates and in relit views on the synthetic ones; 0.08 and 0.15 keep most of the
/// gain, 0.15 with the smaller losses.
pub const DEFAULT_DISPLAY_PEDESTAL: f32 = 0.15;

/// The residual's coded units for `params`: [`BuildParams::residual_domain`], linear for the
/// separate components.
fn effective_domain(params: &BuildParams) -> ResidualDomain {
    match params.residual {
        ResidualMode::Unfiltered => params.residual_domain,
        ResidualMode::Separate => ResidualDomain::Linear,
    }
}

/// The separation a build of `capture` with `params` uses: `params.separation`, else the one of
/// the capture's kind. Refused where it needs filtered photographs a view lacks (kind `none`),
/// naming the view, and where the kinds of the views differ without a choice.
pub fn separation_method(capture: &Capture, params: &BuildParams) -> Result<Separation, Error> {
    let file = capture.source.join("capture.json");
    let method = match params.separation {
        Some(m) => m,
        None => match capture.uniform_separation() {
            Some(kind) => Separation::for_kind(kind).ok_or_else(|| {
                Error::invalid(
                    &file,
                    "separation",
                    "the capture has separation \"none\" (no filtered photographs): build it \
                     with --separation color or --separation multiview",
                )
            })?,
            None => {
                return Err(Error::invalid(
                    &file,
                    "views[].separation",
                    "the views have different separation kinds; choose one with --separation \
                     (color or multiview use the unfiltered photographs alone)",
                ))
            }
        },
    };
    if let Some(i) = capture.first_unfiltered_only() {
        if method.needs_filtered() {
            return Err(Error::invalid(
                &file,
                format!("views[{i}].filtered"),
                format!(
                    "absent (separation \"none\"), but --separation {} reads the filtered \
                     photographs: use --separation color or --separation multiview",
                    method.name()
                ),
            ));
        }
        if params.residual == ResidualMode::Separate {
            return Err(Error::invalid(
                &file,
                format!("views[{i}].filtered"),
                "absent (separation \"none\"), but --residual separate codes the diffuse \
                 residual against the filtered photographs: use --residual unfiltered",
            ));
        }
    }
    Ok(method)
}

/// What every stage of a build computes from the capture and the options before it touches a
/// photograph: cheap and deterministic, so that the processes of a chunked build
/// ([`crate::chunked`]) each compute it and agree to the bit.
#[derive(Debug, Clone)]
pub struct Setup {
    /// The separation the build uses.
    pub method: Separation,
    /// Position bits of the coded mesh.
    pub mesh_bits: u8,
    /// The MESH section.
    pub mesh_bytes: Vec<u8>,
    /// The mesh as the decoder will see it (refined by `mesh_refine` levels).
    pub mesh: wavetex_geometry::Mesh,
    /// Levels of PN refinement of the decoded mesh ([`crate::refine`]).
    pub mesh_refine: u32,
    /// What [`MeshRefine::Auto`] measured.
    pub refine_auto: Option<RefineChoice>,
    /// Unwrapping settings.
    pub unwrap: UnwrapParams,
    /// The conditions as the decoder sees them: COND holds `f32`, and the display domain's
    /// reference values (`crate::display`) must be the decoder's to the bit.
    pub conds: Vec<Condition>,
    /// The views' operators, kept from the unwrapping for the back-projection and the
    /// residual's re-solve within [`crate::memory::operator_cache_bytes`]
    /// ([`wavetex_capture::operators`]; a copy of the setup starts with none kept).
    pub operators: ViewOperators,
}

impl Setup {
    /// The setup of a build of `capture` with `params`; the mesh coding runs as stage `mesh`.
    pub fn new(
        capture: &Capture,
        params: &BuildParams,
        stages: &mut Stages,
        progress: &dyn Progress,
    ) -> Result<Setup, Error> {
        let method = separation_method(capture, params)?;
        let mesh_bits = params.mesh_bits.unwrap_or_else(|| auto_mesh_bits(capture));
        let ModelMesh {
            bytes: mesh_bytes,
            mesh,
            refine: mesh_refine,
            refine_auto,
        } = stages.run(progress, "mesh", 1, || {
            model_mesh(capture, params, mesh_bits)
        })?;
        let conds: Vec<Condition> = decode_conditions(&encode_conditions(
            &capture
                .views
                .iter()
                .map(|v| Condition {
                    camera_center: v.camera.center(),
                    light: v.light,
                    turntable_deg: v.turntable_deg,
                })
                .collect::<Vec<_>>(),
        )?)?;
        Ok(Setup {
            method,
            mesh_bits,
            mesh_bytes,
            mesh,
            mesh_refine,
            refine_auto,
            unwrap: unwrap_params(params),
            conds,
            operators: ViewOperators::new(
                capture.views.len(),
                crate::memory::operator_cache_bytes(capture.max_view_work_bytes),
            ),
        })
    }

    /// The atlas for the decoder's mesh and the capture's cameras.
    pub fn atlas(&self, capture: &Capture) -> wavetex_geometry::Atlas {
        wavetex_geometry::Atlas::build(&self.mesh, &capture.cameras(), &self.unwrap.atlas)
    }

    /// Surface-transform weights (layout surface; empty for patches), from the camera centres
    /// as the decoder will have them.
    pub fn surface_weights(
        &self,
        atlas: &wavetex_geometry::Atlas,
        params: &BuildParams,
    ) -> Vec<f32> {
        match params.layout {
            Layout::Surface => {
                let centers: Vec<nalgebra::Point3<f64>> =
                    self.conds.iter().map(|c| c.camera_center).collect();
                surface_weights(atlas, &centers)
            }
            Layout::Patches => Vec::new(),
        }
    }
}

/// The unwrapped observations the fit stage ([`fit_stage`]) starts from.
pub struct FitStageInput<'a> {
    /// The capture.
    pub capture: &'a Capture,
    /// The build's setup.
    pub setup: &'a Setup,
    /// The atlas the observations were unwrapped onto.
    pub atlas: &'a wavetex_geometry::Atlas,
    /// Diffuse observations.
    pub diffuse: TexelViews,
    /// Specular observations.
    pub specular: TexelViews,
    /// Unfiltered observations.
    pub unfiltered: TexelViews,
    /// Weights per texel-view.
    pub weight: Vec<f32>,
}

/// What the fit stage hands to the residual and the container: everything a chunked build
/// keeps in its `fit.bin`, and what follows from it.
#[derive(Debug, Clone)]
pub struct FitOutcome {
    /// Cast-shadow test per texel-view `[view * n_texels + texel]` (true = lit).
    pub lit: Vec<bool>,
    /// Weights per texel-view.
    pub weight: Vec<f32>,
    /// The NORM section, when the build codes a normal map.
    pub normal_bytes: Option<Vec<u8>>,
    /// Shading normals as decoded (empty: the mesh's).
    pub normals: Vec<nalgebra::Vector3<f64>>,
    /// The normal stage's figures.
    pub normal_report: Option<NormalsReport>,
    /// The back-projection's figures ([`crate::backproject`]).
    pub back_projection: BackProjectReport,
    /// The fit's figures.
    pub fit_report: FitReport,
    /// Quantizer steps of the parameter maps.
    pub steps: ParamSteps,
    /// How [`SpecularStep::Auto`] set the specular steps' factor.
    pub specular_step_auto: Option<SpecularStepChoice>,
    /// The PARM section.
    pub param_bytes: Vec<u8>,
    /// The parameter maps as decoded ([`decode_parameters`]).
    pub decoded: wavetex_reflectance::Parameters,
    /// Surface-transform weights ([`Setup::surface_weights`]).
    pub surface_w: Vec<f32>,
}

/// [`fit_stage`]'s result: the outcome, and the encoder's side of it.
pub struct FitStageOutput {
    /// What the later stages need.
    pub out: FitOutcome,
    /// Diffuse observations after the separation.
    pub diffuse: TexelViews,
    /// Specular observations after the separation.
    pub specular: TexelViews,
    /// The fitted parameters before they were coded.
    pub fitted: wavetex_reflectance::Parameters,
}

/// The parameter maps as a decoder reads them from `param_bytes`, with the shading `normals`
/// and the specular `lobe`; the fit stage and every later stage of a chunked build take them
/// from here.
pub fn decode_parameters(
    atlas: &wavetex_geometry::Atlas,
    params: &BuildParams,
    param_bytes: &[u8],
    surface_w: &[f32],
    normals: Vec<nalgebra::Vector3<f64>>,
    lobe: wavetex_reflectance::SpecularModel,
) -> Result<wavetex_reflectance::Parameters, Error> {
    let mut decoded = match params.layout {
        Layout::Patches => decode_params(atlas, param_bytes, &params.wavelet)?,
        Layout::Surface => decode_params_surface(atlas, param_bytes, surface_w)?,
    };
    decoded.normals = normals;
    decoded.lobe = lobe;
    Ok(decoded)
}

/// Stages 3 to 5: cast shadows, the separation, normals, the reflectance fit, and the
/// parameter maps coded and decoded.
pub fn fit_stage(
    input: FitStageInput<'_>,
    params: &BuildParams,
    stages: &mut Stages,
    progress: &dyn Progress,
) -> Result<FitStageOutput, Error> {
    let FitStageInput {
        capture,
        setup,
        atlas,
        diffuse,
        specular,
        unfiltered,
        weight,
    } = input;
    let nv = capture.views.len();
    let nt = atlas.texel_count;
    let conds = &setup.conds;
    let mesh = &setup.mesh;
    // 3. Cast shadows per view.
    let lit: Vec<bool> = stages.run(progress, "shadows", nv as u64, || {
        let per_view: Vec<Vec<bool>> = conds
            .par_iter()
            .map(|c| {
                let m = lit_mask(mesh, atlas, &c.light, params.shadow_resolution);
                progress.advance(1);
                m
            })
            .collect();
        per_view.concat()
    });
    // 3a. Separation (issue #17): the polarizers' split as unwrapped, corrected (linear), or
    // replaced by one from the unfiltered observations alone, before anything uses the diffuse.
    let (diffuse, specular) = match setup.method {
        Separation::Circular => (diffuse, specular),
        Separation::Linear => {
            let (mut diffuse, mut specular) = (diffuse, specular);
            let cameras = capture.cameras();
            let linear_views: Vec<bool> = capture
                .views
                .iter()
                .map(|v| v.separation == SeparationKind::Linear)
                .collect();
            stages.run(progress, "separation", 1, || {
                correct_linear(
                    &LinearInput {
                        weight: &weight,
                        positions: atlas.texel_positions(),
                        normals: atlas.texel_normals(),
                        cameras: &cameras,
                        linear_views: &linear_views,
                        analyzer_deg: capture.analyzer_deg,
                    },
                    params.separation_params.linear_ior,
                    &mut diffuse,
                    &mut specular,
                )
            });
            (diffuse, specular)
        }
        method => {
            let lights: Vec<wavetex_geometry::Light> = conds.iter().map(|c| c.light).collect();
            let Separated {
                diffuse, specular, ..
            } = stages.run(progress, "separation", 1, || {
                separate(
                    &SeparationInput {
                        unfiltered: &unfiltered,
                        weight: &weight,
                        lit: &lit,
                        positions: atlas.texel_positions(),
                        normals: atlas.texel_normals(),
                        lights: &lights,
                    },
                    method,
                    &params.separation_params,
                )
            })?;
            (diffuse, specular)
        }
    };
    drop(unfiltered);
    // 4. Fit.
    let views: Vec<ViewCondition> = conds
        .iter()
        .map(|c| ViewCondition {
            camera_center: c.camera_center,
            light: c.light,
        })
        .collect();
    let graph = atlas.texel_graph();
    let surface_w = setup.surface_weights(atlas, params);
    // 4a. Normals: estimated or baked, coded, and continued with as decoded.
    // A normal map needs the surface layout: `auto` keeps the mesh normals in the patch layout.
    let source = match (&params.normals, params.layout) {
        (NormalSource::Auto, Layout::Patches) => &NormalSource::Mesh,
        (NormalSource::Mesh | NormalSource::Auto, _) | (_, Layout::Surface) => &params.normals,
        (_, Layout::Patches) => {
            return Err(Error::option(
                "normals",
                "a normal map needs the surface layout (--layout surface)",
            ))
        }
    };
    let StageNormals {
        bytes: mut normal_bytes,
        mut normals,
        report: mut normal_report,
    } = stages.run(progress, "normals", 1, || {
        shading_normals(&NormalStage {
            source,
            mesh,
            atlas,
            observations: NormalInput {
                positions: atlas.texel_positions(),
                normals: atlas.texel_normals(),
                views: &views,
                diffuse: &diffuse.data,
                weight: &weight,
                lit: &lit,
                layout: ObsLayout::ViewMajor,
                graph: TexelGraph {
                    offsets: &graph.offsets,
                    neighbors: &graph.neighbors,
                },
            },
            estimate: &params.normal_estimate,
            bake: &params.normal_bake,
            weights: &surface_w,
            step: params.effective_normal_step(),
            map: params.map_params(),
        })
    })?;
    let shade_normals: &[nalgebra::Vector3<f64>] = if normals.is_empty() {
        atlas.texel_normals()
    } else {
        &normals
    };
    // The fit's view of the observations (the refinement and the refit change the normals; the
    // back-projection the diffuse observations).
    let base = FitInput {
        positions: atlas.texel_positions(),
        normals: shade_normals,
        views: &views,
        diffuse: &[],
        specular: &[],
        weight: &weight,
        lit: &lit,
        graph: TexelGraph {
            offsets: &graph.offsets,
            neighbors: &graph.neighbors,
        },
    };
    let (mut fitted, mut fit_report) = stages.run(progress, "fit", nt as u64, || {
        fit(
            &FitInput {
                diffuse: &diffuse.data,
                specular: &specular.data,
                ..base
            },
            &params.fit,
        )
    })?;
    // 4b. The diffuse observations sharpened across the views, and the fit rerun on them. The
    // fit's copy: the stage hands on the separation's diffuse as it was (the residual's plain
    // form, `separation-report` and the encoder side read it).
    let rounds = params.effective_back_projection();
    let mut sharpened: Option<TexelViews> = None;
    let mut back_projection = BackProjectReport::default();
    if rounds > 0 && setup.method != Separation::Circular {
        back_projection.skipped = Some(format!(
            "the {} separation's diffuse is not the filtered photographs'",
            setup.method.name()
        ));
    } else if rounds > 0 {
        let bp = BackProjectInput {
            capture,
            mesh,
            atlas,
            conds,
            lit: &lit,
            weight: &weight,
            unwrap: &residual_unwrap_params(params),
            operators: &setup.operators,
        };
        let sharp = sharpened.insert(diffuse.clone());
        for _ in 0..rounds {
            let round = stages.run(progress, "back-projection", nv as u64, || {
                back_project_round(&bp, &fitted, sharp)
            })?;
            (fitted, fit_report) =
                stages.run(progress, "back-projection fit", nt as u64, || {
                    fit(
                        &FitInput {
                            diffuse: &sharp.data,
                            specular: &specular.data,
                            ..base
                        },
                        &params.fit,
                    )
                })?;
            back_projection.rounds += 1;
            back_projection.mean_gain.push(round.mean_gain);
            back_projection.passed.push(round.passed);
        }
    }
    let observed = FitInput {
        diffuse: &sharpened.as_ref().unwrap_or(&diffuse).data,
        specular: &specular.data,
        ..base
    };
    // Photometric normals (the diffuse estimate) are refined from the highlights. The first fit
    // ran on the estimate as decoded (its map, coded in the normal stage, is then replaced), so
    // the lobes the search holds fixed are the ones a build without the refinement codes.
    let photometric = normal_report
        .as_ref()
        .is_some_and(|r| r.estimate.is_some() && !normals.is_empty());
    if let (Some(hp), true) = (&params.highlight_normals, photometric) {
        let refined = stages.run(progress, "highlight normals", 1, || -> Result<_, Error> {
            let (refined, hrep) = wavetex_reflectance::refine_from_highlights(
                &observed,
                &fitted,
                &fit_report,
                &params.fit,
                hp,
            )?;
            let bytes = crate::surface::encode_normals_surface(
                atlas,
                &refined,
                &surface_w,
                params.effective_normal_step(),
                &params.map_params(),
            )?;
            let decoded = crate::surface::decode_normals_surface(atlas, &bytes, &surface_w)?;
            Ok((bytes, decoded, hrep))
        })?;
        let (bytes, decoded, hrep) = refined;
        (fitted, fit_report) = stages.run(progress, "refit", nt as u64, || {
            let input = FitInput {
                normals: &decoded,
                ..observed
            };
            fit(&input, &params.fit)
        })?;
        if let Some(r) = normal_report.as_mut() {
            r.bytes = bytes.len();
            r.highlights = Some(hrep);
        }
        normal_bytes = Some(bytes);
        normals = decoded;
    }
    smooth_specular(&mut fitted, &graph, params.specular_smoothing);
    fitted.normals.clone_from(&normals);
    // 5. Parameter maps, coded; continue with the decoded ones.
    let keep_steps = ParamSteps::for_keep(params.keep);
    let (steps, specular_step_auto) = match (params.param_steps, params.specular_step) {
        (Some(s), _) => (s, None),
        (None, SpecularStep::Factor(f)) => (keep_steps.with_specular_factor(f), None),
        (None, SpecularStep::Auto) => {
            let choice = specular_factor(&fit_report.precision, &keep_steps);
            (keep_steps.with_specular_factor(choice.factor), Some(choice))
        }
    };
    let param_bytes = stages.run(progress, "parameters", 1, || -> Result<_, Error> {
        match params.layout {
            Layout::Patches => encode_params(atlas, &fitted, &steps, &params.wavelet),
            Layout::Surface => {
                let st = steps.surface_channel_steps();
                let mut coded = fitted.clone();
                if params.flatten_weak_sigma {
                    flatten_weak_sigma(&mut coded, steps.ks);
                }
                encode_params_surface(atlas, &coded, &surface_w, &st, &params.map_params())
            }
        }
    })?;
    let decoded = decode_parameters(
        atlas,
        params,
        &param_bytes,
        &surface_w,
        normals.clone(),
        fitted.lobe,
    )?;
    Ok(FitStageOutput {
        out: FitOutcome {
            lit,
            weight,
            normal_bytes,
            normals,
            normal_report,
            back_projection,
            fit_report,
            steps,
            specular_step_auto,
            param_bytes,
            decoded,
            surface_w,
        },
        diffuse,
        specular,
        fitted,
    })
}

/// What the last stage ([`finish`]) puts into the file.
pub struct FinishInput<'a> {
    /// The capture.
    pub capture: &'a Capture,
    /// The build's setup.
    pub setup: &'a Setup,
    /// The atlas.
    pub atlas: &'a wavetex_geometry::Atlas,
    /// The fit stage's outcome.
    pub fit: &'a FitOutcome,
    /// Residual components as [`BuildParams::residual`] asks, before filling: owned where the
    /// caller does not need them after, so that their coding fills them in place instead of a
    /// copy (one value per texel-view and component less at the build's peak).
    pub residual: std::borrow::Cow<'a, [TexelViews]>,
}

/// Stages 6 and 7: the residual coded, the container written and decoded back; returns the
/// bytes, the decoded model and the build's figures.
pub fn finish(
    input: FinishInput<'_>,
    params: &BuildParams,
    stages: &mut Stages,
    progress: &dyn Progress,
) -> Result<(Vec<u8>, Model, BuildReport), Error> {
    let FinishInput {
        capture,
        setup,
        atlas,
        fit,
        residual,
    } = input;
    let nv = capture.views.len();
    let nt = atlas.texel_count;
    let mesh = &setup.mesh;
    let conds = &setup.conds;
    let circular = is_full_turn(capture);
    let cond_bytes = encode_conditions(conds)?;
    let domain = effective_domain(params);
    let (resid_bytes, resid_stats) = stages.run(progress, "wavelet", 1, || {
        if domain == ResidualDomain::Srgb {
            // The reference the decoder will compute: the decoded mesh, atlas, parameters and
            // conditions (`conds` went through COND's f32 above, and `lit` was tested on them).
            let reference =
                reference_texels(mesh, atlas, &fit.decoded, conds, Shadows::Given(&fit.lit));
            return code_residual(
                atlas,
                residual,
                &fit.weight,
                &fit.surface_w,
                circular,
                Some(reference),
                params,
            );
        }
        code_residual(
            atlas,
            residual,
            &fit.weight,
            &fit.surface_w,
            circular,
            None,
            params,
        )
    })?;
    // 7. Container.
    let (w, h) = capture.image_size();
    let lobe = params.fit.specular;
    let normal_bytes = &fit.normal_bytes;
    let steps = fit.steps;
    let meta = Meta {
        format: format_for(normal_bytes.is_some(), lobe, domain, setup.mesh_refine).into(),
        mesh_refine: setup.mesh_refine,
        specular: lobe,
        normal_map: normal_bytes.is_some(),
        residual_domain: domain,
        shadow_resolution: (domain != ResidualDomain::Linear).then_some(params.shadow_resolution),
        display_pedestal: (domain != ResidualDomain::Linear).then_some(params.display_pedestal),
        wavelet: params.wavelet.clone(),
        keep: params.keep,
        patch_size: params.patch_size,
        residual: params.residual,
        layout: params.layout,
        texels: nt,
        views: nv,
        width: w,
        height: h,
        summary: json!({
            "capture": capture.source.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
            "triangles": mesh.triangles.len(),
            "mesh_bits": setup.mesh_bits,
            "texels_per_pixel": params.texels_per_pixel,
            "step_ratio": params.step_ratio,
            "param_steps": steps,
            "normals": &params.normals,
            "normal_step": normal_bytes.as_ref().map(|_| params.effective_normal_step()),
            "kept_coefficients": resid_stats.kept,
            "coefficients": resid_stats.coefficients,
        }),
    };
    let meta_json =
        serde_json::to_value(&meta).map_err(|e| Error::encode("META", e.to_string()))?;
    let mut c = Container::with_meta(&meta_json)?;
    c.push(tags::MESH, setup.mesh_bytes.clone());
    let atlas_bytes = match atlas.classes() {
        Some(tc) => encode_atlas_classes(mesh, tc)?,
        None => encode_atlas(mesh, &atlas.layout())?,
    };
    c.push(tags::ATLAS, atlas_bytes);
    c.push(tags::COND, cond_bytes);
    c.push(tags::PARAMS, fit.param_bytes.clone());
    if let Some(b) = normal_bytes {
        c.push(tags::NORMALS, b.clone());
    }
    c.push(tags::RESIDUAL, resid_bytes);
    let bytes = c.to_bytes()?;
    // The file is this build's own output: decoded without the reader's default memory budget.
    let model = stages.run(progress, "decode", 1, || {
        Model::from_bytes_with(&bytes, &crate::Limits::no_limits())
    })?;
    let raw_bytes = capture
        .views
        .iter()
        .map(|v| (v.camera.width * v.camera.height * 3) as usize)
        .sum::<usize>();
    let resid_section = model
        .sections
        .iter()
        .find(|s| s.0 == "RESD")
        .map_or(0, |s| s.1);
    let report = BuildReport {
        sections: model.sections.clone(),
        bytes: bytes.len(),
        raw_bytes,
        ratio: raw_bytes as f64 / bytes.len() as f64,
        bits_per_coefficient: if resid_stats.kept > 0 {
            resid_section as f64 * 8.0 / resid_stats.kept as f64
        } else {
            0.0
        },
        residual: resid_stats,
        fit: fit.fit_report.clone(),
        normals: fit.normal_report.clone(),
        back_projection: fit.back_projection.clone(),
        mesh_refine: setup.mesh_refine,
        mesh_refine_auto: setup.refine_auto,
        specular_step_auto: fit.specular_step_auto,
        texels: nt,
        view_operators: {
            let (built, reused) = setup.operators.counts();
            ViewOperatorCounts { built, reused }
        },
        seconds: stages.to_map(),
    };
    Ok((bytes, model, report))
}

/// The start of a build that does not depend on `keep`: the [`Setup`] (coded mesh, atlas
/// settings, conditions) and the unwrapped views. [`build_prepared`] builds any keep from it with
/// the same bytes as [`build`]; `eval` prepares once for all its keeps.
pub struct Prepared {
    setup: Setup,
    unwrapped: Unwrapped,
    /// The options it was prepared with.
    params: BuildParams,
    /// The times of its stages, which every build from it reports as its own.
    stages: Stages,
}

/// Stages 1 and 2 of [`build`] (mesh and unwrapping) for `params`, whose `keep` does not matter.
pub fn prepare(
    capture: &Capture,
    params: &BuildParams,
    progress: &dyn Progress,
) -> Result<Prepared, Error> {
    let mut stages = Stages::default();
    let nv = capture.views.len();
    // 1. Mesh: code it, and continue with exactly what the decoder will see.
    let setup = Setup::new(capture, params, &mut stages, progress)?;
    // 2. Unwrap.
    let unwrapped = stages.run(progress, "unwrap", nv as u64, || {
        unwrap_mesh_with(
            capture,
            &setup.mesh,
            &setup.unwrap,
            &|| progress.advance(1),
            &setup.operators,
        )
    })?;
    Ok(Prepared {
        setup,
        unwrapped,
        params: params.clone(),
        stages,
    })
}

/// [`build`] from `prepared`, which must have been prepared from `capture` with `params` but for
/// `keep` (an error otherwise). The unwrapped views are copied, so `prepared` serves again; the
/// report's stage times include the preparation's.
pub fn build_prepared(
    capture: &Capture,
    prepared: &Prepared,
    params: &BuildParams,
    progress: &dyn Progress,
) -> Result<Built, Error> {
    prepared.check(params)?;
    let (unwrapped, stages) = (prepared.unwrapped.clone(), prepared.stages.clone());
    from_prepared_parts(
        capture,
        &prepared.setup,
        unwrapped,
        stages,
        params,
        progress,
    )
}

/// [`build_prepared`] for the last build from `prepared`: its unwrapped views are moved into
/// the build instead of copied (the same bytes; one copy of them less at the build's peak).
pub fn build_prepared_last(
    capture: &Capture,
    prepared: Prepared,
    params: &BuildParams,
    progress: &dyn Progress,
) -> Result<Built, Error> {
    prepared.check(params)?;
    let Prepared {
        setup,
        unwrapped,
        stages,
        ..
    } = prepared;
    from_prepared_parts(capture, &setup, unwrapped, stages, params, progress)
}

/// The build of [`build_prepared`] and [`build_prepared_last`] from the preparation's parts.
fn from_prepared_parts(
    capture: &Capture,
    setup: &Setup,
    unwrapped: Unwrapped,
    stages: Stages,
    params: &BuildParams,
    progress: &dyn Progress,
) -> Result<Built, Error> {
    let (file, encoder) = build_from(capture, setup, unwrapped, stages, params, true, progress)?;
    Ok(with_encoder(file, encoder))
}

impl Prepared {
    /// Refuses `params` unless they are the preparation's but for `keep`.
    fn check(&self, params: &BuildParams) -> Result<(), Error> {
        let same = BuildParams {
            keep: self.params.keep,
            ..params.clone()
        };
        if same != self.params {
            return Err(Error::option(
                "prepared",
                "prepared with other options than keep's: prepare again",
            ));
        }
        Ok(())
    }
}

/// [`Built`] from [`build_from`]'s result when it was asked to keep the encoder's side.
fn with_encoder(file: BuiltFile, encoder: Option<EncoderSide>) -> Built {
    Built {
        bytes: file.bytes,
        model: file.model,
        report: file.report,
        encoder: encoder.expect("build_from keeps the encoder's side when asked to"),
    }
}

/// Builds a model of `capture`: [`Setup`], unwrapping, [`fit_stage`], the residual and
/// [`finish`], in one process ([`crate::chunked`] runs the same stages as separate jobs).
pub fn build(
    capture: &Capture,
    params: &BuildParams,
    progress: &dyn Progress,
) -> Result<Built, Error> {
    let Prepared {
        setup,
        unwrapped,
        stages,
        ..
    } = prepare(capture, params, progress)?;
    let (file, encoder) = build_from(capture, &setup, unwrapped, stages, params, true, progress)?;
    Ok(with_encoder(file, encoder))
}

/// [`build`] for writing the file alone: the same bytes, model and report, without the
/// encoder's side ([`EncoderSide`]). Its unwrapped diffuse and specular observations (12 bytes
/// per texel-view each) are dropped once the residual is formed, before the residual's coding,
/// where a build's memory peaks: `wavetex build` takes this.
pub fn build_file(
    capture: &Capture,
    params: &BuildParams,
    progress: &dyn Progress,
) -> Result<BuiltFile, Error> {
    let Prepared {
        setup,
        unwrapped,
        stages,
        ..
    } = prepare(capture, params, progress)?;
    Ok(build_from(capture, &setup, unwrapped, stages, params, false, progress)?.0)
}

/// Stages 3-7 of [`build`] from its setup and unwrapped views.
fn build_from(
    capture: &Capture,
    setup: &Setup,
    u: Unwrapped,
    mut stages: Stages,
    params: &BuildParams,
    keep_encoder: bool,
    progress: &dyn Progress,
) -> Result<(BuiltFile, Option<EncoderSide>), Error> {
    let nv = capture.views.len();
    // One layout from here to the coders: view-major, as unwrapping wrote it.
    let Unwrapped {
        atlas,
        diffuse,
        specular,
        unfiltered,
        weight,
        ..
    } = u;
    let atlas = &atlas;
    let FitStageOutput {
        out: fit,
        diffuse,
        specular,
        fitted,
    } = fit_stage(
        FitStageInput {
            capture,
            setup,
            atlas,
            diffuse,
            specular,
            unfiltered,
            weight,
        },
        params,
        &mut stages,
        progress,
    )?;
    // 6. Residual.
    let residual: Vec<TexelViews> = stages.run(progress, "residual", nv as u64, || {
        if params.residual_prior {
            return model_prior_residual(
                &ModelPrior {
                    capture,
                    mesh: &setup.mesh,
                    atlas,
                    decoded: &fit.decoded,
                    conds: &setup.conds,
                    lit: &fit.lit,
                    weight: &fit.weight,
                    unwrap: &residual_unwrap_params(params),
                    operators: &setup.operators,
                },
                params.residual,
                0..nv,
                progress,
            );
        }
        let (rd, rs) = residual_components(
            atlas,
            &fit.decoded,
            &setup.conds,
            &fit.lit,
            &diffuse,
            &specular,
            &fit.weight,
            progress,
        );
        Ok(match params.residual {
            ResidualMode::Separate => vec![rd, rs],
            ResidualMode::Unfiltered => {
                let mut sum = rd;
                for (a, b) in sum.data.iter_mut().zip(&rs.data) {
                    for c in 0..3 {
                        a[c] += b[c];
                    }
                }
                vec![sum]
            }
        })
    })?;
    // The views are solved for the last time: their kept operators go before the coding's
    // peak (a later build from the same setup builds and keeps them again).
    setup.operators.clear();
    // Without the encoder's side, the observations go before the coding's peak.
    let observations = keep_encoder.then_some((diffuse, specular));
    // The coder fills the residual in place; the encoder's side keeps the unfilled one (the
    // copy the coder made before).
    let kept_residual = keep_encoder.then(|| residual.clone());
    let (bytes, model, report) = finish(
        FinishInput {
            capture,
            setup,
            atlas,
            fit: &fit,
            residual: std::borrow::Cow::Owned(residual),
        },
        params,
        &mut stages,
        progress,
    )?;
    let encoder = observations
        .zip(kept_residual)
        .map(|((diffuse, specular), residual)| EncoderSide {
            diffuse,
            specular,
            weight: fit.weight,
            residual,
            fitted,
            conditions: setup.conds.clone(),
            lit: fit.lit,
        });
    Ok((
        BuiltFile {
            bytes,
            model,
            report,
        },
        encoder,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use wavetex_reflectance::{Parameters, TexelStatus};

    #[test]
    fn weak_lobes_take_the_weighted_mean_sigma() {
        let mut p = Parameters {
            kd: vec![[0.5; 3]; 4],
            ks: vec![[0.3; 3], [0.1; 3], [0.001; 3], [0.0; 3]],
            sigma: vec![0.1, 0.3, 0.02, 0.5],
            status: vec![TexelStatus::Fitted; 4],
            normals: Vec::new(),
            lobe: Default::default(),
        };
        flatten_weak_sigma(&mut p, 0.01);
        // (0.3 * 0.1 + 0.1 * 0.3) / 0.4 = 0.15 for the two weak texels; the strong keep theirs.
        assert_eq!(&p.sigma[..2], &[0.1, 0.3]);
        for s in &p.sigma[2..] {
            assert!((s - 0.15).abs() < 1e-6, "{s}");
        }
        // No strong lobe at all: nothing to take a mean of, nothing changes.
        let mut q = p.clone();
        q.ks = vec![[0.0; 3]; 4];
        let before = q.sigma.clone();
        flatten_weak_sigma(&mut q, 0.01);
        assert_eq!(q.sigma, before);
    }
}
