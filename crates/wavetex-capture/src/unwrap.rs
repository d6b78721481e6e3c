//! Unwrapping: for every view and atlas texel, an observation (RGB) and a weight, for the diffuse
//! (`gain * filtered`) and unfiltered images, and specular = unfiltered - diffuse. A view with a
//! parallel-polarizer photograph (kind `linear`) takes the two-image form instead, specular =
//! `gain/2 * (parallel - filtered)` (see `docs/CAPTURE.md`); a view without a filtered photograph
//! (kind `none`) has diffuse = unfiltered and specular 0 until a separation from the unfiltered
//! views replaces them.
//!
//! Per view: rasterize the mesh with `samples_per_axis^2` sub-samples per pixel, build the
//! geometry crate's [`SampleMatrix`] `A` (pixels x texels, row sum = coverage), take the plain
//! bilinear samples `x0` at each texel's projection, and (method [`UnwrapMethod::LeastSquares`])
//! solve
//!
//! `min_x  sum_p m_p |(A x)_p - (b_p - (1 - c_p) bg_p)|^2 + lambda |x - x0|^2`
//!
//! with a few conjugate-gradient steps from `x0` over the texels visible in the view, so that
//! rendering the atlas back reproduces the view. `m_p` marks pixels that carry a measurement: valid
//! in the image and covered by the object; partially covered silhouette pixels enter with the
//! background `bg_p` the model is rendered over, the capture's declared one
//! ([`Silhouette::CaptureBackground`], the default), or are excluded ([`Silhouette::Exclude`]), or
//! have `bg_p` estimated from the nearest uncovered pixels ([`Silhouette::EstimateBackground`]).
//!
//! Saturated pixels: a pixel carries a measurement only where it is valid (unsaturated, finite)
//! in every image of the view, and all the view's images are solved over those same pixels, so
//! the split stays a per-pixel difference of images (with a parallel photograph,
//! `gain/2 * (parallel - filtered)` equals `unfiltered - gain * filtered` wherever the
//! polarization model holds). A texel is *tainted* in a view when an invalid pixel lies in its
//! column of `A` or among the four pixels of its bilinear start; a tainted texel is unobserved,
//! and the pixels whose rows hold one leave the data term, so that its start (the clipped codes)
//! does not pull the values of its neighbours through the shared pixels. Without that, the
//! specular of a sphere whose bright checker squares clip in the unfiltered photographs came out
//! 29% off in the observed texel-views (against the same scene at half exposure; 5% with these
//! masks), and the one- and two-image forms of `--separation linear` differed by 54%
//! (`crates/wavetex/tests/separation_linear.rs`).
//!
//! Weights: a texel-view has weight 1 when the texel is visible (used, front-facing, unoccluded,
//! inside the image), not tainted, and the pixel nearest its projection is valid in every image,
//! else 0 (and its values are 0). Views run in parallel; each view's result depends only on its own
//! inputs, so the output is identical for any thread count.

use rayon::prelude::*;
use wavetex_geometry::{
    bilinear_gather, rasterize, Atlas, AtlasParams, Camera, RasterParams, SampleMatrix,
};

use crate::capture::{Capture, View};
use crate::image::ImageRgb;
use crate::operators::{ViewOperator, ViewOperators};
use crate::solve::{solve_tikhonov, Rgb, SolveParams};
use crate::CaptureError;
pub use wavetex_geometry::TexelViews;

/// How texel values are obtained from a view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UnwrapMethod {
    /// Least squares so that rendering the atlas reproduces the view (CG from the bilinear samples).
    LeastSquares,
    /// Plain bilinear samples at each texel's projection (the baseline).
    Bilinear,
}

/// Treatment of partially covered (silhouette) pixels in the least-squares fit.
///
/// The default is [`Silhouette::CaptureBackground`]: a rendering of the model is composited over
/// the capture's declared background where it covers a pixel only partly (that is how `eval`
/// scores it), so the fit that makes the rendering reproduce the view uses the same forward model.
/// Measured on spot-36 (`cargo run --release -p wavetex --example err_where -- CAPTURE 100`,
/// default build at density 0.67, keep 100; docs/RESULTS.md "Silhouette pixels"): input RMSE 2.13 with
/// [`Silhouette::Exclude`] (the partly covered pixels, 3.6% of the object's pixels, carried 61% of
/// the squared error at RMSE 8.7), 1.90 with [`Silhouette::EstimateBackground`] (the photographs
/// show a lit turntable behind the object's lower edge, which that estimate removes and a
/// rendering over the declared black does not show), 1.42 with the declared background.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Silhouette {
    /// Only pixels with full coverage enter the fit.
    Exclude,
    /// Pixels with coverage > 0 enter the fit, with the background estimated as the mean of the
    /// uncovered pixels within a 5 x 5 window (excluded when there is none).
    EstimateBackground,
    /// Pixels with coverage > 0 enter the fit over this background (linear RGB), so that
    /// rendering the atlas over it reproduces the view, silhouette pixels included, whatever
    /// else the photograph shows behind the object there.
    Known([f32; 3]),
    /// [`Silhouette::Known`] with the capture's declared `background` (black when not given):
    /// the background the model is composited over when it is rendered and scored.
    CaptureBackground,
}

/// Parameters of [`unwrap`].
#[derive(Debug, Clone, PartialEq)]
pub struct UnwrapParams {
    /// Sub-samples per pixel axis for rasterization and the sample matrix.
    pub samples_per_axis: u32,
    /// Method.
    pub method: UnwrapMethod,
    /// Conjugate-gradient settings (iterations, Tikhonov weight).
    pub solve: SolveParams,
    /// Silhouette pixel treatment.
    pub silhouette: Silhouette,
    /// Atlas parameters.
    pub atlas: AtlasParams,
}

impl UnwrapParams {
    /// These parameters with [`Silhouette::CaptureBackground`] replaced by the capture's
    /// declared background.
    pub fn for_capture(&self, capture: &Capture) -> UnwrapParams {
        let mut p = self.clone();
        if p.silhouette == Silhouette::CaptureBackground {
            p.silhouette = Silhouette::Known(capture.background);
        }
        p
    }
}

/// The pipeline's atlas density: [`wavetex_geometry::atlas::DEFAULT_TEXELS_PER_PIXEL`] (one
/// constant, also `AtlasParams::default()`'s).
pub use wavetex_geometry::atlas::DEFAULT_TEXELS_PER_PIXEL;

impl Default for UnwrapParams {
    fn default() -> Self {
        UnwrapParams {
            samples_per_axis: 4,
            method: UnwrapMethod::LeastSquares,
            solve: SolveParams::default(),
            silhouette: Silhouette::CaptureBackground,
            atlas: AtlasParams::default(),
        }
    }
}

/// Result of [`unwrap`].
#[derive(Debug, Clone)]
pub struct Unwrapped {
    /// The atlas.
    pub atlas: Atlas,
    /// Number of views.
    pub n_views: usize,
    /// Diffuse observations `gain * filtered`.
    pub diffuse: TexelViews,
    /// Specular observations `unfiltered - diffuse` (signed).
    pub specular: TexelViews,
    /// Unfiltered observations.
    pub unfiltered: TexelViews,
    /// Weight per texel-view, `[view * n_texels + texel]` like the values (0 = unobserved).
    pub weight: Vec<f32>,
    /// Parameters used.
    pub params: UnwrapParams,
}

impl Unwrapped {
    /// Weight of `(view, texel)`.
    pub fn weight_at(&self, view: usize, texel: usize) -> f32 {
        self.weight[self.unfiltered.index(view, texel)]
    }
    /// Fraction of texel-views (over texels that belong to a triangle) with weight > 0.
    pub fn observed_fraction(&self) -> f64 {
        let used: Vec<usize> = (0..self.atlas.texel_count)
            .filter(|&t| self.atlas.is_texel_used(t))
            .collect();
        let total = used.len() * self.n_views;
        if total == 0 {
            return 0.0;
        }
        let mut n = 0usize;
        for v in 0..self.n_views {
            n += used.iter().filter(|&&t| self.weight_at(v, t) > 0.0).count();
        }
        n as f64 / total as f64
    }
    /// Fraction of observed (weight > 0) texel-view channel values whose specular part is negative.
    pub fn negative_specular_fraction(&self) -> f64 {
        let (mut neg, mut tot) = (0usize, 0usize);
        for (s, &w) in self.specular.data.iter().zip(&self.weight) {
            if w > 0.0 {
                tot += 3;
                neg += s.iter().filter(|&&x| x < 0.0).count();
            }
        }
        if tot == 0 {
            0.0
        } else {
            neg as f64 / tot as f64
        }
    }
}

/// Rasterizes `camera` at `samples_per_axis` and builds its sample matrix.
pub fn view_operator(
    capture_mesh: &wavetex_geometry::Mesh,
    atlas: &Atlas,
    camera: &Camera,
    samples_per_axis: u32,
) -> (wavetex_geometry::Raster, SampleMatrix) {
    let raster = rasterize(
        capture_mesh,
        camera,
        &RasterParams {
            samples_per_axis: samples_per_axis.max(1),
            ..RasterParams::default()
        },
    );
    let a = SampleMatrix::build(atlas, &raster);
    (raster, a)
}

/// Estimated background per pixel: mean of the uncovered (coverage 0), valid pixels within a
/// 5 x 5 window; `None` when there is none.
fn estimate_background(img: &ImageRgb, a: &SampleMatrix) -> Vec<Option<Rgb>> {
    let (w, h) = (img.width as i64, img.height as i64);
    (0..img.len())
        .map(|p| {
            let cov = a.coverage(p);
            if cov <= 0.0 || cov >= 1.0 {
                return None;
            }
            let (x, y) = ((p as i64) % w, (p as i64) / w);
            let (mut s, mut n) = ([0.0f32; 3], 0u32);
            for yy in (y - 2).max(0)..=(y + 2).min(h - 1) {
                for xx in (x - 2).max(0)..=(x + 2).min(w - 1) {
                    let q = (yy * w + xx) as usize;
                    if a.coverage(q) == 0.0 && img.valid[q] {
                        for c in 0..3 {
                            s[c] += img.data[q][c];
                        }
                        n += 1;
                    }
                }
            }
            (n > 0).then(|| s.map(|v| v / n as f32))
        })
        .collect()
}

/// Which pixels and texels of one view carry a measurement ([`view_masks`]).
struct ViewMasks {
    /// Per pixel: valid (unsaturated, finite) in every image of the view.
    valid: Vec<bool>,
    /// Per pixel: used in the least-squares data term: valid, and no texel of its row is
    /// [`ViewMasks::tainted`].
    measured: Vec<bool>,
    /// Per texel: its value depends on an invalid pixel (the pixel is in the texel's column of
    /// `A`, or among the four pixels of its bilinear start).
    tainted: Vec<bool>,
}

/// The masks of a view (module doc, "Saturated pixels"): one validity for all its images, so
/// that every image is solved over the same pixels and the split (a per-pixel difference of
/// images) stays linear; texels whose value would depend on a saturated pixel, and the rows that
/// would couple them to their neighbours.
fn view_masks(view: &View, atlas: &Atlas, a: &SampleMatrix) -> ViewMasks {
    let cam = &view.camera;
    let valid: Vec<bool> = (0..view.unfiltered.len())
        .map(|p| {
            let ok = |img: &Option<ImageRgb>| img.as_ref().is_none_or(|i| i.valid[p]);
            view.unfiltered.valid[p] && ok(&view.filtered) && ok(&view.parallel)
        })
        .collect();
    let mut tainted = vec![false; atlas.texel_count];
    if valid.iter().all(|&v| v) {
        return ViewMasks {
            measured: valid.clone(),
            valid,
            tainted,
        };
    }
    for p in (0..valid.len()).filter(|&p| !valid[p]) {
        for &t in a.row(p).0 {
            if let Some(x) = tainted.get_mut(t as usize) {
                *x = true;
            }
        }
    }
    let (w, h) = (i64::from(cam.width), i64::from(cam.height));
    for (t, flag) in tainted.iter_mut().enumerate() {
        if *flag || !atlas.is_texel_used(t) {
            continue;
        }
        let Some((u, v, _)) = cam.project(&atlas.texel_position(t)) else {
            continue;
        };
        if !(u.is_finite() && v.is_finite()) || w == 0 || h == 0 {
            continue;
        }
        // The bilinear start's four pixels, as `bilinear_gather` clamps them.
        let x0 = u.clamp(0.0, (w - 1) as f64).floor() as i64;
        let y0 = v.clamp(0.0, (h - 1) as f64).floor() as i64;
        let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
        *flag = [(x0, y0), (x1, y0), (x0, y1), (x1, y1)]
            .iter()
            .any(|&(x, y)| !valid[(y * w + x) as usize]);
    }
    let measured = (0..valid.len())
        .map(|p| valid[p] && a.row(p).0.iter().all(|&t| !tainted[t as usize]))
        .collect();
    ViewMasks {
        valid,
        measured,
        tainted,
    }
}

/// Solves one image of one view; `values` is the linear image (already scaled by the gain when
/// it is the diffuse one), `measured` the pixels of the data term ([`ViewMasks::measured`]).
/// With `prior`, the least-squares fit starts from and is pulled toward `prior` instead of the
/// bilinear samples (see [`solve_with_prior`]).
#[allow(clippy::too_many_arguments)]
fn solve_image(
    atlas: &Atlas,
    camera: &Camera,
    a: &SampleMatrix,
    img: &ImageRgb,
    measured: &[bool],
    visible: &[bool],
    params: &UnwrapParams,
    prior: Option<&[Rgb]>,
) -> Vec<Rgb> {
    let gathered = match prior {
        Some(p) => p.to_vec(),
        None => bilinear_gather(atlas, camera, &img.data, img.width, img.height),
    };
    if params.method == UnwrapMethod::Bilinear && prior.is_none() {
        return gathered
            .into_iter()
            .zip(visible)
            .map(|(v, &ok)| if ok { v } else { [0.0; 3] })
            .collect();
    }
    let bg = match params.silhouette {
        Silhouette::EstimateBackground => estimate_background(img, a),
        Silhouette::Known(g) => vec![Some(g); img.len()],
        // Resolved to `Known` by every caller that has the capture ([`UnwrapParams::for_capture`]);
        // black is the format's default background.
        Silhouette::CaptureBackground => vec![Some([0.0; 3]); img.len()],
        Silhouette::Exclude => vec![None; img.len()],
    };
    let mut b = img.data.clone();
    let mask: Vec<bool> = (0..img.len())
        .map(|p| {
            let c = a.coverage(p);
            if !measured[p] || c <= 0.0 {
                return false;
            }
            if c >= 1.0 {
                return true;
            }
            match bg[p] {
                Some(g) => {
                    for k in 0..3 {
                        b[p][k] -= (1.0 - c) * g[k];
                    }
                    true
                }
                None => false,
            }
        })
        .collect();
    // Diagonal of A^T M A (Jacobi preconditioner); texels with a non-zero column are solved too,
    // even where the centre-point visibility test failed (partly visible texels at silhouettes
    // and occlusion boundaries), so that rendering the atlas reproduces the view.
    let mut diag = vec![0.0f32; gathered.len()];
    for (p, _) in mask.iter().enumerate().filter(|(_, &m)| m) {
        let (idx, w) = a.row(p);
        for (&t, &wt) in idx.iter().zip(w) {
            if let Some(d) = diag.get_mut(t as usize) {
                *d += wt * wt;
            }
        }
    }
    let free: Vec<bool> = visible
        .iter()
        .zip(&diag)
        .map(|(&v, &d)| v || d > 0.0)
        .collect();
    let x0: Vec<Rgb> = gathered
        .into_iter()
        .zip(&free)
        .map(|(v, &ok)| if ok || prior.is_some() { v } else { [0.0; 3] })
        .collect();
    solve_tikhonov(
        |x, out| a.apply(x, out),
        |y, out| a.apply_transpose(y, out),
        &mask,
        &b,
        &x0,
        &free,
        Some(&diag),
        &params.solve,
    )
}

/// One view's unwrapped values in atlas texel order.
struct ViewResult {
    diffuse: Vec<Rgb>,
    unfiltered: Vec<Rgb>,
    /// `gain/2 * (parallel - filtered)` where the view has a parallel image.
    specular: Option<Vec<Rgb>>,
    weight: Vec<f32>,
}

/// `gain * img`, the diffuse scale of a filtered (or parallel) image.
fn scaled(img: &ImageRgb, gain: [f32; 3]) -> ImageRgb {
    let mut out = img.clone();
    for p in &mut out.data {
        *p = crate::separate::diffuse(gain, *p);
    }
    out
}

fn unwrap_view(
    atlas: &Atlas,
    view: &View,
    op: &ViewOperator,
    gain: [f32; 3],
    params: &UnwrapParams,
) -> ViewResult {
    let cam = &view.camera;
    let (a, visible) = (&op.matrix, &op.visible);
    let masks = view_masks(view, atlas, a);
    // Weight: visible, untainted, and the nearest pixel is valid in every image.
    let (w, h) = (cam.width as i64, cam.height as i64);
    let weight: Vec<f32> = (0..atlas.texel_count)
        .map(|t| {
            if !visible[t] || masks.tainted[t] {
                return 0.0;
            }
            let Some((u, v, _)) = cam.project(&atlas.texel_position(t)) else {
                return 0.0;
            };
            let (x, y) = (u.round() as i64, v.round() as i64);
            if x < 0 || y < 0 || x >= w || y >= h {
                return 0.0;
            }
            if masks.valid[(y * w + x) as usize] {
                1.0
            } else {
                0.0
            }
        })
        .collect();
    let observed: Vec<bool> = weight.iter().map(|&x| x > 0.0).collect();
    let solve =
        |img: &ImageRgb| solve_image(atlas, cam, a, img, &masks.measured, &observed, params, None);
    let (diffuse, unfiltered) = match &view.filtered {
        Some(f) => rayon::join(|| solve(&scaled(f, gain)), || solve(&view.unfiltered)),
        None => {
            let u = solve(&view.unfiltered);
            (u.clone(), u)
        }
    };
    // Two-image form: (gain * parallel - gain * filtered) / 2, both through the same solve.
    let specular = view.parallel.as_ref().map(|p| {
        solve(&scaled(p, gain))
            .iter()
            .zip(&diffuse)
            .map(|(xp, d)| std::array::from_fn(|c| 0.5 * (xp[c] - d[c])))
            .collect()
    });
    ViewResult {
        diffuse,
        unfiltered,
        specular,
        weight,
    }
}

/// Model priors of one view for [`solve_with_prior`], per atlas texel: the model's diffuse
/// radiance (for the diffuse image, when asked) and its total radiance (for the unfiltered image).
#[derive(Debug, Clone, Copy)]
pub struct ViewPrior<'a> {
    /// Prior of the diffuse image (`None`: do not solve it).
    pub diffuse: Option<&'a [Rgb]>,
    /// Prior of the unfiltered image.
    pub unfiltered: &'a [Rgb],
}

/// Re-solves view `view` of `capture` on `atlas` (built for `mesh`) with the least squares of
/// the module doc, but started from and pulled toward a prior (the reflection model's texel
/// values for that view) instead of the bilinear samples:
///
/// `min_x  sum_p m_p |(A x)_p - b_p|^2 + lambda |x - prior|^2`.
///
/// `x - prior` is then the residual with the least energy that reproduces the view: the atlas
/// has several texels per pixel, so `A` has a null space, and a residual taken against the
/// plain unwrapping carries that null space's part of `x0 - prior`, which costs bits and renders
/// to nothing (or, once lossily coded, to noise). Returns `(diffuse, unfiltered)` per texel.
pub fn solve_with_prior(
    capture: &Capture,
    mesh: &wavetex_geometry::Mesh,
    atlas: &Atlas,
    view: usize,
    prior: ViewPrior<'_>,
    params: &UnwrapParams,
    ops: &ViewOperators,
) -> Result<(Option<Vec<Rgb>>, Vec<Rgb>), CaptureError> {
    let (diffuse, unfiltered) = solve_images_with_prior(
        capture,
        mesh,
        atlas,
        view,
        [prior.diffuse, Some(prior.unfiltered)],
        params,
        ops,
    )?;
    Ok((diffuse, unfiltered.unwrap_or_default()))
}

/// [`solve_with_prior`] of the diffuse image alone (`gain * filtered`), pulled toward `prior`:
/// `None` where the view has no filtered photograph. The back-projection of the diffuse
/// observations (the facade's `backproject`) re-solves every view this way.
pub fn solve_diffuse_with_prior(
    capture: &Capture,
    mesh: &wavetex_geometry::Mesh,
    atlas: &Atlas,
    view: usize,
    prior: &[Rgb],
    params: &UnwrapParams,
    ops: &ViewOperators,
) -> Result<Option<Vec<Rgb>>, CaptureError> {
    Ok(solve_images_with_prior(capture, mesh, atlas, view, [Some(prior), None], params, ops)?.0)
}

/// A view's diffuse and unfiltered images as re-solved (`None`: not solved).
type SolvedImages = (Option<Vec<Rgb>>, Option<Vec<Rgb>>);

/// The view's diffuse and unfiltered images solved toward their priors (`[diffuse,
/// unfiltered]`; `None`: that image is not solved).
fn solve_images_with_prior(
    capture: &Capture,
    mesh: &wavetex_geometry::Mesh,
    atlas: &Atlas,
    view: usize,
    [prior_diffuse, prior_unfiltered]: [Option<&[Rgb]>; 2],
    params: &UnwrapParams,
    ops: &ViewOperators,
) -> Result<SolvedImages, CaptureError> {
    let params = &params.for_capture(capture);
    let v = capture.views[view].images()?;
    let v = v.as_ref();
    let cam = &v.camera;
    let op = ops.get(view, mesh, atlas, cam, params.samples_per_axis);
    let (a, visible) = (&op.matrix, &op.visible);
    let gain = capture.gain_f32();
    let masks = view_masks(v, atlas, a);
    let diffuse = match (prior_diffuse, &v.filtered) {
        (Some(pd), Some(f)) => Some(solve_image(
            atlas,
            cam,
            a,
            &scaled(f, gain),
            &masks.measured,
            visible,
            params,
            Some(pd),
        )),
        _ => None,
    };
    let unfiltered = prior_unfiltered.map(|pu| {
        solve_image(
            atlas,
            cam,
            a,
            &v.unfiltered,
            &masks.measured,
            visible,
            params,
            Some(pu),
        )
    });
    Ok((diffuse, unfiltered))
}

/// Builds the atlas for the capture's cameras and unwraps every view.
pub fn unwrap(capture: &Capture, params: &UnwrapParams) -> Result<Unwrapped, CaptureError> {
    let atlas = Atlas::build(&capture.mesh, &capture.cameras(), &params.atlas);
    unwrap_with_atlas(capture, atlas, params)
}

/// Unwraps every view onto a given atlas (built for `capture.mesh`).
pub fn unwrap_with_atlas(
    capture: &Capture,
    atlas: Atlas,
    params: &UnwrapParams,
) -> Result<Unwrapped, CaptureError> {
    unwrap_views(
        capture,
        &capture.mesh,
        atlas,
        params,
        &|| {},
        &ViewOperators::none(),
    )
}

/// Builds the atlas for `mesh` (in place of `capture.mesh`, e.g. the mesh as its decoder will
/// see it, without copying the capture's images) and unwraps every view, calling `on_view`
/// once as each view is done (from the worker threads).
pub fn unwrap_mesh(
    capture: &Capture,
    mesh: &wavetex_geometry::Mesh,
    params: &UnwrapParams,
    on_view: &(dyn Fn() + Sync),
) -> Result<Unwrapped, CaptureError> {
    unwrap_mesh_with(capture, mesh, params, on_view, &ViewOperators::none())
}

/// [`unwrap_mesh`] keeping the views' operators in `ops` for the solves that follow
/// ([`crate::operators`]).
pub fn unwrap_mesh_with(
    capture: &Capture,
    mesh: &wavetex_geometry::Mesh,
    params: &UnwrapParams,
    on_view: &(dyn Fn() + Sync),
    ops: &ViewOperators,
) -> Result<Unwrapped, CaptureError> {
    let atlas = Atlas::build(mesh, &capture.cameras(), &params.atlas);
    unwrap_views(capture, mesh, atlas, params, on_view, ops)
}

fn unwrap_views(
    capture: &Capture,
    mesh: &wavetex_geometry::Mesh,
    atlas: Atlas,
    params: &UnwrapParams,
    on_view: &(dyn Fn() + Sync),
    ops: &ViewOperators,
) -> Result<Unwrapped, CaptureError> {
    check_texel_view_budget(capture, atlas.texel_count, params)?;
    ops.fit_to_store(atlas.texel_count as u64 * capture.views.len() as u64);
    let rows = unwrap_view_range(
        capture,
        mesh,
        &atlas,
        params,
        0..capture.views.len(),
        on_view,
        ops,
    )?;
    Ok(Unwrapped::from_rows(capture, atlas, params, vec![rows]))
}

/// Bytes per texel and view that a build's arrays of one value per texel-view take together at
/// its peak (the residual's coding: the residual, its transform's coefficients, the weights and
/// what the fit keeps), besides the decoded images and the views in flight, which the budget
/// bounds apart. Measured from the peak resident memory of `wavetex build --keep 1` less the
/// held images (docs/RESULTS.md, "Build memory: large arrays spilled to scratch files past the budget"): 70
/// bytes on a 256² 60-view capture (5.07 M texel-views) and a 512² 36-view one (7.59 M), 88 on
/// spot-36 (0.93 M), where the process's fixed part weighs more.
pub const TEXEL_VIEW_PEAK_BYTES: u64 = 80;

/// Refuses an atlas of `texels` texels whose texel-view arrays over the capture's views would
/// pass [`Capture::max_texel_view_bytes`] ([`TEXEL_VIEW_PEAK_BYTES`] each): the error names the
/// counts, the estimate, the budget and what to change. Called before any view is unwrapped
/// (and by the stages of a chunked build that hold the merged arrays: fit and encode).
pub fn check_texel_view_budget(
    capture: &Capture,
    texels: usize,
    params: &UnwrapParams,
) -> Result<(), CaptureError> {
    let views = capture.views.len();
    let estimate = (texels as u64)
        .saturating_mul(views as u64)
        .saturating_mul(TEXEL_VIEW_PEAK_BYTES);
    if estimate <= capture.max_texel_view_bytes {
        return Ok(());
    }
    Err(CaptureError::OverBudget {
        capture: capture.source.clone(),
        texels,
        views,
        per: TEXEL_VIEW_PEAK_BYTES,
        estimate,
        budget: capture.max_texel_view_bytes,
        texels_per_pixel: params.atlas.texels_per_pixel,
        room: capture.texel_view_room.clone(),
    })
}

/// Bytes per sub-sample of a view in flight: its raster (triangle, barycentrics, depth,
/// facing) and the sample matrix built from it, as they add to the peak resident memory.
/// Measured: a second view in flight added 257 MB to the peak of a 1024² x 24 build (15.3
/// bytes per sub-sample), about 990 MB at 2048² (14.7 with its decoded images); see
/// [`view_work_bytes`].
pub const VIEW_BYTES_PER_SAMPLE: u64 = 16;

/// Bytes one view takes while it is unwrapped or re-solved, estimated: its decoded images (13
/// bytes per pixel and image, [`crate::capture::decoded_image_bytes`]) when they are not held,
/// and [`VIEW_BYTES_PER_SAMPLE`] per sub-sample (`samples_per_axis^2` per pixel) for its
/// raster and sample matrix. Measured against the peak resident memory of builds with one and
/// two views in flight (docs/RESULTS.md, "Views in flight").
pub fn view_work_bytes(view: &View, samples_per_axis: u32) -> u64 {
    let px = u64::from(view.camera.width) * u64::from(view.camera.height);
    let images = 1 + u64::from(view.filtered.is_some()) + u64::from(view.parallel.is_some());
    let decoded = if view.images_held() {
        0
    } else {
        13 * images * px
    };
    let s = u64::from(samples_per_axis.max(1));
    decoded + px * s * s * VIEW_BYTES_PER_SAMPLE
}

/// How many of the views `views` are processed at once within
/// [`Capture::max_view_work_bytes`]: at least one, at most the worker threads.
pub fn views_in_flight(
    capture: &Capture,
    views: std::ops::Range<usize>,
    samples_per_axis: u32,
) -> usize {
    let per_view = capture.views[views]
        .iter()
        .map(|v| view_work_bytes(v, samples_per_axis))
        .max()
        .unwrap_or(1)
        .max(1);
    let fit = capture.max_view_work_bytes / per_view;
    usize::try_from(fit)
        .unwrap_or(usize::MAX)
        .clamp(1, rayon::current_num_threads())
}

/// Runs `f` (a parallel loop over views) with at most `n` views in flight: in a pool of `n`
/// worker threads when that is fewer than the current pool's. Results never depend on the
/// thread count. Should the pool not start (the system refuses threads), `f` runs in the
/// current pool, which only costs the memory bound.
pub fn with_views_in_flight<T: Send>(n: usize, f: impl FnOnce() -> T + Send) -> T {
    if n >= rayon::current_num_threads() {
        return f();
    }
    match rayon::ThreadPoolBuilder::new().num_threads(n).build() {
        Ok(pool) => pool.install(f),
        Err(_) => f(),
    }
}

/// The unwrapped rows of a range of views ([`unwrap_view_range`]), as a chunked build hands
/// them from its unwrap stage to its fit stage; [`Unwrapped::from_rows`] joins them.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewRows {
    /// The views, of the capture's.
    pub views: std::ops::Range<usize>,
    /// Diffuse observations of those views (`n_views` = `views.len()`).
    pub diffuse: TexelViews,
    /// Unfiltered observations.
    pub unfiltered: TexelViews,
    /// Weights, `[i * n_texels + texel]` for the `i`-th view of the range.
    pub weight: Vec<f32>,
    /// Per view of the range: the two-image specular of a view with a parallel photograph.
    pub parallel: Vec<Option<Vec<Rgb>>>,
}

/// Unwraps the views `views` of `capture` onto `atlas` (built for `mesh`), calling `on_view`
/// once as each view is done (from the worker threads). Each view's values depend on its own
/// inputs alone, so any split of the views into ranges gives the same rows.
pub fn unwrap_view_range(
    capture: &Capture,
    mesh: &wavetex_geometry::Mesh,
    atlas: &Atlas,
    params: &UnwrapParams,
    views: std::ops::Range<usize>,
    on_view: &(dyn Fn() + Sync),
    ops: &ViewOperators,
) -> Result<ViewRows, CaptureError> {
    let resolved = params.for_capture(capture);
    let params = &resolved;
    let gain = capture.gain_f32();
    let n_views = views.len();
    let nt = atlas.texel_count;
    let mut diffuse = TexelViews::zeros(n_views, nt);
    let mut unfiltered = diffuse.clone();
    let mut weight = vec![0.0f32; n_views * nt];
    // Each view is decoded where its images are not held ([`View::images`]) and its values go
    // straight into its rows of the stores: one view per worker thread in flight, no second
    // copy of the texel-view values. Collected in order, so the first error is deterministic.
    let rows = nt.max(1);
    let in_flight = views_in_flight(capture, views.clone(), params.samples_per_axis);
    let per_view: Vec<Result<Option<Vec<Rgb>>, CaptureError>> =
        with_views_in_flight(in_flight, || {
            capture.views[views.clone()]
                .par_iter()
                .enumerate()
                .zip(diffuse.data.par_chunks_mut(rows))
                .zip(unfiltered.data.par_chunks_mut(rows))
                .zip(weight.par_chunks_mut(rows))
                .map(|((((i, v), d), u), w)| {
                    let view = v.images()?;
                    let op = ops.get(
                        views.start + i,
                        mesh,
                        atlas,
                        &view.camera,
                        params.samples_per_axis,
                    );
                    let r = unwrap_view(atlas, &view, &op, gain, params);
                    d.copy_from_slice(&r.diffuse);
                    u.copy_from_slice(&r.unfiltered);
                    w.copy_from_slice(&r.weight);
                    on_view();
                    Ok(r.specular)
                })
                .collect()
        });
    let mut parallel = Vec::with_capacity(n_views);
    for r in per_view {
        parallel.push(r?);
    }
    Ok(ViewRows {
        views,
        diffuse,
        unfiltered,
        weight,
        parallel,
    })
}

impl Unwrapped {
    /// Joins the rows of consecutive view ranges that together cover every view of `capture`
    /// once, in order (a single range is moved, not copied), and takes the specular
    /// observations from them.
    ///
    /// # Panics
    /// When the ranges do not cover the views in order (the caller's invariant; a chunked
    /// build checks its work files before it joins them).
    pub fn from_rows(
        capture: &Capture,
        atlas: Atlas,
        params: &UnwrapParams,
        rows: Vec<ViewRows>,
    ) -> Unwrapped {
        let n_views = capture.views.len();
        let nt = atlas.texel_count;
        let mut next = 0;
        for r in &rows {
            assert_eq!(r.views.start, next, "view ranges out of order");
            next = r.views.end;
        }
        assert_eq!(next, n_views, "view ranges do not cover the views");
        let (diffuse, unfiltered, weight, parallel) = if rows.len() == 1 {
            let r = rows.into_iter().next().expect("one range");
            (r.diffuse, r.unfiltered, r.weight, r.parallel)
        } else {
            let mut diffuse = Vec::with_capacity(n_views * nt);
            let mut unfiltered = Vec::with_capacity(n_views * nt);
            let mut weight = Vec::with_capacity(n_views * nt);
            let mut parallel = Vec::with_capacity(n_views);
            for r in rows {
                diffuse.extend_from_slice(&r.diffuse.data);
                unfiltered.extend_from_slice(&r.unfiltered.data);
                weight.extend_from_slice(&r.weight);
                parallel.extend(r.parallel);
            }
            let tv = |data| TexelViews {
                n_views,
                n_texels: nt,
                data,
            };
            (tv(diffuse), tv(unfiltered), weight, parallel)
        };
        let mut specular = unfiltered.clone();
        for (s, d) in specular.data.iter_mut().zip(&diffuse.data) {
            *s = crate::separate::specular(*s, *d);
        }
        for (v, sp) in parallel.iter().enumerate() {
            if let Some(sp) = sp {
                specular.view_mut(v).copy_from_slice(sp);
            }
        }
        Unwrapped {
            atlas,
            n_views,
            diffuse,
            specular,
            unfiltered,
            weight,
            params: params.for_capture(capture),
        }
    }
}
