//! The surface residual codec: one transform over the whole surface instead of one per patch.
//!
//! Each texel's view sequence is transformed by a 1-D periodization DWT along the views; then, for
//! every view coefficient and colour channel, the values of all texels form a signal on the surface,
//! transformed by a region-adaptive hierarchical transform ([`wavetex_wavelet::Raht`]) over the
//! texel positions. Its weights are what the decoder can compute from the file alone: per texel the
//! sum over the captured camera centres of `max(0, n . d)` (how much of the texel the views saw,
//! without occlusion), so texels no camera faces take no part and cost no bits, and the transform is
//! orthonormal in the norm that weights a texel by how often and how squarely it is seen.
//!
//! The `keep`% largest coefficients over the whole model set one quantizer step (their smallest
//! magnitude); every coefficient is rounded to it and then, in coding order, each index is weighed
//! against one step toward zero by distortion plus `rdo_lambda` times its bits in the coder's
//! present contexts (rate-distortion optimized quantization, [`TreeCoder::encode_rdo`]; with
//! `rdo_lambda` 0, all but the `keep`% largest are zeroed, the paper's selection). The indices are
//! coded by [`wavetex_codec::tree::TreeCoder`], whose contexts follow both trees (surface parent,
//! view parent).
//!
//! Data flow: [`TexelViews`] (as the patch codec takes them) -> [`encode_surface`] -> bytes (the
//! `RESD` section with layout `surface`) -> [`decode_surface`] -> [`TexelViews`].
//!
//! The parameter maps ([`encode_params_surface`]) and the normal map
//! ([`encode_normals_surface`]) go through the same RAHT over all used texels, rounded to their
//! steps; with [`MapParams::predictive`] (the default) each column may instead use the
//! predictive RAHT ([`Raht::forward_predictive`]: every octree level's detail coded as its
//! difference from a trilinear prediction out of the level above, G-PCC's scheme), chosen per
//! column by error plus [`MAP_LAMBDA`] times bits.
//!
//! Stream layout (little endian): `u32 n_views`, `u8 view_levels`, `u8 components`,
//! `u8 grid_bits` (bit [`SIBLING_FLAG`] set: the tree coder's sibling contexts are on),
//! `f32 step`, `u32 coded_texels`, then the tree coder's stream.

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use wavetex_codec::bytes::ByteReader;
use wavetex_codec::quant::Quantizer;
use wavetex_codec::tree::{TreeCoder, TreeShape, NO_PARENT};
use wavetex_codec::CodecError;
use wavetex_geometry::Atlas;
use wavetex_wavelet::{keep_count, select_largest_pooled, Plan, Raht, RahtParams, Wavelet};

use crate::residual::{
    check_header, dyadic_levels, from_opponent, to_opponent, ResidualStats, TexelViews,
};
use crate::Error;

/// Options of [`encode_surface`].
#[derive(Debug, Clone, PartialEq)]
pub struct SurfaceParams {
    /// Wavelet of the view axis (PyWavelets name).
    pub wavelet: String,
    /// Percentage of coefficients to keep (0..=100).
    pub keep_percent: f64,
    /// Quantizer step as a fraction of the selection threshold.
    pub step_ratio: f64,
    /// Most levels along the view axis.
    pub max_view_levels: usize,
    /// Smallest quantizer step (linear radiance units).
    pub min_step: f32,
    /// Grid bits per axis of the surface transform's octree.
    pub grid_bits: u32,
    /// Rounding offset of the quantizer (`0.5`: round to nearest; smaller widens the dead zone
    /// of every bin, as video encoders' rounding offsets do). Without rate-distortion
    /// optimization only.
    pub rounding: f32,
    /// Lagrange multiplier of the rate-distortion optimized quantization, in squared steps per
    /// bit ([`TreeCoder::encode_rdo`]); the step is still the `keep`% threshold times
    /// `step_ratio`, but every coefficient is rounded to it and each index is weighed against
    /// one step toward zero by its bits, instead of zeroing all but the `keep`% largest. 0 keeps
    /// the largest `keep`% (the paper's selection). Default [`DEFAULT_RDO_LAMBDA`].
    pub rdo_lambda: f64,
    /// Code the residual with the tree coder's sibling contexts
    /// ([`TreeCoder::with_sibling_contexts`]; flagged by [`SIBLING_FLAG`]). `false` writes the
    /// stream of earlier files.
    pub sibling_contexts: bool,
    /// Passes of the refill of unobserved texel-views ([`encode_surface_observed`]; 0: the fill
    /// the caller made is coded as it is).
    pub fill_passes: usize,
    /// Threshold of the refill's projection, as a multiple of the `keep`% selection threshold:
    /// each pass keeps only the transform coefficients at least this large.
    pub fill_threshold: f32,
}

/// Default [`SurfaceParams::fill_passes`] and [`SurfaceParams::fill_threshold`]; docs/RESULTS.md
/// ("Unobserved texel-views refilled by projection") has the sweep.
pub const DEFAULT_FILL_PASSES: usize = 1;
/// See [`DEFAULT_FILL_PASSES`].
pub const DEFAULT_FILL_THRESHOLD: f32 = 4.0;

/// Bit of the residual section's `grid_bits` byte that says its stream uses the tree coder's
/// sibling contexts ([`TreeCoder::with_sibling_contexts`]); streams without it decode as before.
pub const SIBLING_FLAG: u8 = 0x80;

/// Default [`SurfaceParams::rdo_lambda`]; docs/RESULTS.md ("Shape-aware atlas pairing and
/// rate-distortion optimized quantization") has the sweep.
pub const DEFAULT_RDO_LAMBDA: f64 = 0.2;

impl Default for SurfaceParams {
    fn default() -> Self {
        SurfaceParams {
            wavelet: "db4".into(),
            keep_percent: 2.0,
            step_ratio: 1.0,
            max_view_levels: 3,
            min_step: 1e-4,
            grid_bits: 12,
            rounding: 0.5,
            rdo_lambda: DEFAULT_RDO_LAMBDA,
            sibling_contexts: true,
            fill_passes: DEFAULT_FILL_PASSES,
            fill_threshold: DEFAULT_FILL_THRESHOLD,
        }
    }
}

/// Texel positions as the surface transform takes them.
fn texel_points(atlas: &Atlas) -> Vec<[f64; 3]> {
    atlas
        .texel_positions()
        .iter()
        .map(|p| [p.x, p.y, p.z])
        .collect()
}

/// Per texel of `atlas`: the surface transform's weight, from the camera centres alone (rounded to
/// `f32` as the conditions section stores them, so encoder and decoder agree bit for bit).
pub fn surface_weights(atlas: &Atlas, camera_centers: &[Point3<f64>]) -> Vec<f32> {
    let centers: Vec<[f64; 3]> = camera_centers
        .iter()
        .map(|c| [c.x, c.y, c.z].map(|x| f64::from(x as f32)))
        .collect();
    let pos = atlas.texel_positions();
    let nrm = atlas.texel_normals();
    (0..atlas.texel_count)
        .into_par_iter()
        .map(|t| {
            if !atlas.is_texel_used(t) {
                return 0.0;
            }
            let (p, n) = (pos[t], nrm[t]);
            let mut w = 0.0f64;
            for c in &centers {
                let d = [c[0] - p.x, c[1] - p.y, c[2] - p.z];
                let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                if len > 0.0 {
                    let cos = (n.x * d[0] + n.y * d[1] + n.z * d[2]) / len;
                    if cos > 0.05 {
                        w += cos;
                    }
                }
            }
            w as f32
        })
        .collect()
}

/// The two trees and the transforms of one model.
pub(crate) struct Layout {
    pub(crate) raht: Raht,
    pub(crate) plan: Option<Plan<f32>>,
    pub(crate) n_comp: usize,
    pub(crate) nv: usize,
    row_class: Vec<u8>,
    col_parent: Vec<u32>,
    col_class: Vec<u8>,
    /// The tree coder's sibling contexts ([`SIBLING_FLAG`]).
    pub(crate) siblings: bool,
}

impl Layout {
    fn new(
        atlas: &Atlas,
        weights: &[f32],
        wavelet: &Wavelet,
        nv: usize,
        view_levels: usize,
        n_comp: usize,
        grid_bits: u32,
    ) -> Result<Self, Error> {
        let raht = Raht::new(
            &texel_points(atlas),
            weights,
            &RahtParams { bits: grid_bits },
        )?;
        let plan = if nv > 1 {
            Some(Plan::<f32>::new(wavelet, &[nv], &[view_levels])?)
        } else {
            None
        };
        let row_class = raht.scales().to_vec();
        // Columns: (component, channel, view coefficient k) with k in Mallat order.
        let a0 = nv >> view_levels;
        let band = |k: usize| -> usize {
            if k < a0 {
                0
            } else {
                // d_L is band 1, d_{L-1} band 2, ...
                1 + (usize::BITS - 1 - (k / a0).leading_zeros()) as usize
            }
        };
        let cols = n_comp * 3 * nv;
        let mut col_parent = vec![NO_PARENT; cols];
        let mut col_class = vec![0u8; cols];
        for comp in 0..n_comp {
            for ch in 0..3 {
                let base = (comp * 3 + ch) * nv;
                for k in 0..nv {
                    let c = base + k;
                    col_class[c] = ((comp * 3 + ch) * (view_levels + 1) + band(k)) as u8;
                    col_parent[c] = if k < a0 {
                        if ch > 0 {
                            ((comp * 3) * nv + k) as u32
                        } else {
                            NO_PARENT
                        }
                    } else if k < 2 * a0 {
                        (base + k - a0) as u32
                    } else {
                        (base + k / 2) as u32
                    };
                }
            }
        }
        Ok(Layout {
            raht,
            plan,
            n_comp,
            nv,
            row_class,
            col_parent,
            col_class,
            siblings: false,
        })
    }

    pub(crate) fn cols(&self) -> usize {
        self.n_comp * 3 * self.nv
    }

    pub(crate) fn coder(&self) -> Result<TreeCoder, Error> {
        Ok(TreeCoder::new(&TreeShape {
            row_parent: self.raht.parents(),
            row_class: &self.row_class,
            col_parent: &self.col_parent,
            col_class: &self.col_class,
        })?
        .with_sibling_contexts(self.siblings))
    }
}

/// Encodes the residual components `comps` (1 or 2, same shape; unobserved texel-views already
/// filled) of the texels of `atlas`, with the surface weights `weights` ([`surface_weights`]).
/// Every texel-view counts as observed: [`encode_surface_observed`] is the same with the
/// unobserved ones refilled.
pub fn encode_surface(
    atlas: &Atlas,
    comps: &[&TexelViews],
    weights: &[f32],
    params: &SurfaceParams,
) -> Result<(Vec<u8>, ResidualStats), Error> {
    encode_surface_observed(atlas, comps, weights, None, params)
}

/// [`encode_surface`], told which texel-views hold values that must be coded (`kept[view *
/// n_texels + texel]`: the observed ones, and those a renderer interpolates toward,
/// [`crate::build::refill_kept`]). No view shows the others, so their values are free. The
/// caller's fill there (linear along the views, [`crate::build::fill_unobserved`]) is replaced,
/// [`SurfaceParams::fill_passes`] times, by what the transform's largest coefficients (at least
/// [`SurfaceParams::fill_threshold`] times the selection threshold) reconstruct, with the kept
/// values put back: alternating projections (POCS) onto "sparse in the transform" and "equal to
/// the photographs where they were seen", as shape-adaptive image coders pad a region's outside.
/// The fill then follows the surface's and the views' neighbours instead of one texel's nearest
/// views, and costs fewer coefficients; the decoder is unchanged. Peak memory is as without it
/// (one coefficient and one value matrix, and the mask).
pub fn encode_surface_observed(
    atlas: &Atlas,
    comps: &[&TexelViews],
    weights: &[f32],
    kept: Option<&[bool]>,
    params: &SurfaceParams,
) -> Result<(Vec<u8>, ResidualStats), Error> {
    let nv = comps[0].n_views;
    let nt = atlas.texel_count;
    let n_comp = comps.len();
    let wavelet = Wavelet::from_name(&params.wavelet)?;
    let view_levels = dyadic_levels(nv, params.max_view_levels);
    let mut lay = Layout::new(
        atlas,
        weights,
        &wavelet,
        nv,
        view_levels,
        n_comp,
        params.grid_bits,
    )?;
    lay.siblings = params.sibling_contexts;
    let cols = lay.cols();
    // Per texel: [comp][channel][view] in the opponent basis, then the view transform.
    let mut rows = vec![0.0f32; nt * cols];
    rows.par_chunks_mut(cols).enumerate().for_each(|(t, dst)| {
        for (k, comp) in comps.iter().enumerate() {
            for v in 0..nv {
                let o = to_opponent(comp.data[v * nt + t]);
                for ch in 0..3 {
                    dst[(k * 3 + ch) * nv + v] = o[ch];
                }
            }
        }
    });
    if let Some(plan) = &lay.plan {
        plan.forward_batch(&mut rows)?;
    }
    let mut coeffs = lay.raht.forward_owned(rows, cols)?;
    let total = coeffs.len();
    let k = keep_count(params.keep_percent / 100.0, total);
    let mut sel = select_largest_pooled(&coeffs, k);
    if let Some(kept) = kept {
        if kept.len() != nv * nt {
            return Err(Error::BadOption {
                name: "kept".into(),
                message: format!(
                    "a mask of {} texel-views for {nv} views x {nt} texels",
                    kept.len()
                ),
            });
        }
        for _ in 0..params.fill_passes {
            if sel.is_empty() {
                break;
            }
            let t = sel.threshold as f32 * params.fill_threshold;
            coeffs = refill_pass(&lay, comps, kept, coeffs, t)?;
            sel = select_largest_pooled(&coeffs, k);
        }
    }
    let threshold = if sel.is_empty() {
        1.0
    } else {
        sel.threshold as f32
    };
    let step = (threshold * params.step_ratio as f32).max(params.min_step);
    let quant = Quantizer {
        rounding: params.rounding.clamp(0.0, 0.5),
        ..Quantizer::with_step(step)
    };
    let (stream, q) = if params.rdo_lambda > 0.0 {
        // Every coefficient is a candidate: rounded to the step, then each index weighed
        // against one step toward zero by its bits in the coder's contexts. Scaled in place
        // (the coefficients are not needed after it): no second array at the build's peak.
        let mut x = coeffs;
        x.par_iter_mut().for_each(|c| *c /= step);
        lay.coder()?.encode_rdo(&x, params.rdo_lambda)?
    } else {
        let mut q = vec![0i32; total];
        for &i in &sel.indices {
            q[i] = quant.quantize(coeffs[i]);
        }
        (lay.coder()?.encode(&q)?, q)
    };
    let kept = q.iter().filter(|&&x| x != 0).count();
    let mut out = Vec::with_capacity(stream.len() + 16);
    out.extend_from_slice(&(nv as u32).to_le_bytes());
    out.push(view_levels as u8);
    out.push(n_comp as u8);
    let flag = if params.sibling_contexts {
        SIBLING_FLAG
    } else {
        0
    };
    out.push(params.grid_bits as u8 | flag);
    out.extend_from_slice(&step.to_le_bytes());
    out.extend_from_slice(&(lay.raht.len() as u32).to_le_bytes());
    out.extend_from_slice(&stream);
    let stats = ResidualStats {
        coefficients: total,
        kept,
        bytes: out.len(),
        step,
        view_levels,
    };
    Ok((out, stats))
}

/// One pass of [`encode_surface_observed`]'s refill: `coeffs` with every coefficient below
/// `threshold` zeroed, transformed back, the `kept` texel-views set to `comps` again, and
/// transformed forward.
fn refill_pass(
    lay: &Layout,
    comps: &[&TexelViews],
    kept: &[bool],
    mut coeffs: Vec<f32>,
    threshold: f32,
) -> Result<Vec<f32>, Error> {
    let (nv, cols) = (lay.nv, lay.cols());
    let nt = comps[0].n_texels;
    coeffs.par_iter_mut().for_each(|c| {
        if c.abs() < threshold {
            *c = 0.0;
        }
    });
    let mut rows = lay.raht.inverse_owned(coeffs, cols)?;
    if let Some(plan) = &lay.plan {
        plan.inverse_batch(&mut rows)?;
    }
    rows.par_chunks_mut(cols).enumerate().for_each(|(t, dst)| {
        for (k, comp) in comps.iter().enumerate() {
            for v in (0..nv).filter(|&v| kept[v * nt + t]) {
                let o = to_opponent(comp.data[v * nt + t]);
                for ch in 0..3 {
                    dst[(k * 3 + ch) * nv + v] = o[ch];
                }
            }
        }
    });
    if let Some(plan) = &lay.plan {
        plan.forward_batch(&mut rows)?;
    }
    Ok(lay.raht.forward_owned(rows, cols)?)
}

/// A residual stream's header, checked against the model: the layout it describes, its quantizer
/// step and where the tree coder's stream starts.
pub(crate) struct SurfaceHeader {
    pub(crate) lay: Layout,
    pub(crate) step: f32,
    pub(crate) stream_start: usize,
}

/// Reads and checks the header of a stream written by [`encode_surface`] for the same atlas and
/// weights; it must declare `expected_views` views (checked before anything is allocated).
pub(crate) fn read_header(
    atlas: &Atlas,
    data: &[u8],
    weights: &[f32],
    wavelet: &str,
    expected_views: usize,
) -> Result<SurfaceHeader, Error> {
    let wavelet = Wavelet::from_name(wavelet)?;
    let mut r = ByteReader::new(data, "residual section");
    let nv = r.u32("views")? as usize;
    let view_levels = r.u8("view levels")? as usize;
    let n_comp = r.u8("components")? as usize;
    let grid_byte = r.u8("grid bits")?;
    let siblings = grid_byte & SIBLING_FLAG != 0;
    let grid_bits = u32::from(grid_byte & !SIBLING_FLAG);
    let step = r.f32("step")?;
    let coded = r.u32("coded texels")? as usize;
    check_header(n_comp, step)?;
    if nv != expected_views || view_levels > dyadic_levels(nv, 16) || !(1..=21).contains(&grid_bits)
    {
        return Err(Error::corrupt(format!(
            "residual section: {nv} views, {view_levels} view levels, {grid_bits} grid bits"
        )));
    }
    let mut lay = Layout::new(atlas, weights, &wavelet, nv, view_levels, n_comp, grid_bits)?;
    lay.siblings = siblings;
    if coded != lay.raht.len() {
        return Err(Error::corrupt(format!(
            "residual section: {coded} coded texels, the model's geometry gives {}",
            lay.raht.len()
        )));
    }
    Ok(SurfaceHeader {
        lay,
        step,
        stream_start: r.position(),
    })
}

/// Decodes a stream written by [`encode_surface`] for the same atlas and weights; its header must
/// declare `expected_views` views (checked before anything is allocated).
pub fn decode_surface(
    atlas: &Atlas,
    data: &[u8],
    weights: &[f32],
    wavelet: &str,
    expected_views: usize,
) -> Result<Vec<TexelViews>, Error> {
    let SurfaceHeader {
        lay,
        step,
        stream_start,
    } = read_header(atlas, data, weights, wavelet, expected_views)?;
    let (nv, n_comp) = (lay.nv, lay.n_comp);
    let cols = lay.cols();
    let q = lay.coder()?.decode(&data[stream_start..])?;
    let quant = Quantizer::with_step(step);
    let coeffs: Vec<f32> = q.iter().map(|&x| quant.dequantize(x)).collect();
    drop(q);
    let mut rows = lay.raht.inverse_owned(coeffs, cols)?;
    if let Some(plan) = &lay.plan {
        plan.inverse_batch(&mut rows)?;
    }
    let nt = atlas.texel_count;
    let mut out: Vec<TexelViews> = (0..n_comp).map(|_| TexelViews::zeros(nv, nt)).collect();
    for (k, comp) in out.iter_mut().enumerate() {
        comp.data
            .par_chunks_mut(nt)
            .enumerate()
            .for_each(|(v, row)| {
                for (t, px) in row.iter_mut().enumerate() {
                    let src = &rows[t * cols..(t + 1) * cols];
                    *px = from_opponent(std::array::from_fn(|ch| src[(k * 3 + ch) * nv + v]));
                }
            });
    }
    Ok(out)
}

/// Channels of the parameter maps as the surface codec codes them: `sqrt(K_d)` in the opponent
/// basis (luma, two chroma), `K_s` in the same basis, `sigma`.
pub const PARAM_CHANNELS: usize = 7;

/// Weight of a texel no camera faces, relative to the mean weight: such texels stay in the
/// parameter transform (a relit or novel view may show them) but their detail costs next to
/// nothing, so they decode close to their neighbours' weighted mean.
const PARAM_FLOOR: f32 = 0.01;

fn param_weights(atlas: &Atlas, weights: &[f32]) -> Vec<f32> {
    let (sum, n) = weights
        .iter()
        .filter(|&&w| w > 0.0)
        .fold((0.0f64, 0usize), |(s, n), &w| (s + f64::from(w), n + 1));
    let mean = if n > 0 { (sum / n as f64) as f32 } else { 1.0 };
    weights
        .iter()
        .enumerate()
        .map(|(t, &w)| {
            if atlas.is_texel_used(t) {
                (w / mean).max(PARAM_FLOOR)
            } else {
                0.0
            }
        })
        .collect()
}

/// The RAHT and tree coder of a per-texel map whose channels have the parents `col_parent`.
fn map_layout(
    atlas: &Atlas,
    weights: &[f32],
    grid_bits: u32,
    col_parent: &[u32],
) -> Result<(Raht, TreeCoder), Error> {
    let raht = Raht::new(
        &texel_points(atlas),
        &param_weights(atlas, weights),
        &RahtParams { bits: grid_bits },
    )?;
    let col_class: Vec<u8> = (0..col_parent.len() as u8).collect();
    let coder = TreeCoder::new(&TreeShape {
        row_parent: raht.parents(),
        row_class: raht.scales(),
        col_parent,
        col_class: &col_class,
    })?;
    Ok((raht, coder))
}

/// How a per-texel map (parameters, normals) is transformed before the tree coder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MapParams {
    /// Grid bits per axis of the RAHT's octree (1..=21).
    pub grid_bits: u32,
    /// Let the encoder predict each octree level's high-pass from the level above
    /// ([`Raht::forward_predictive`]) and code the difference, column by column where that
    /// costs less (see [`MAP_LAMBDA`]); `false` codes the plain RAHT coefficients of every
    /// column (the files before [`PREDICTIVE_FLAG`] existed).
    pub predictive: bool,
}

impl Default for MapParams {
    fn default() -> Self {
        MapParams {
            grid_bits: SurfaceParams::default().grid_bits,
            predictive: true,
        }
    }
}

/// Set in a map section's `grid_bits` byte when some of its columns use the predictive RAHT;
/// a byte follows with one bit per column (bit `c`: column `c` is predictive).
pub const PREDICTIVE_FLAG: u8 = 0x80;

/// What a bit of a map is worth, in squared quantizer steps, when the encoder chooses per
/// column between the plain and the predictive transform: the slope of a uniform quantizer's
/// distortion against its rate at high rate, `2 ln 2 / 12` (its distortion `step^2 / 12` falls
/// by that factor per bit). Both transforms quantize with the same step, so this weighs their
/// (small) difference in error against their difference in bytes.
pub const MAP_LAMBDA: f64 = 2.0 * std::f64::consts::LN_2 / 12.0;

/// The columns (of `channels`) whose bit in `mask` is `predictive`.
fn mask_columns(channels: usize, mask: u8, predictive: bool) -> Vec<usize> {
    (0..channels)
        .filter(|&c| (mask >> c & 1 == 1) == predictive)
        .collect()
}

/// The rounded coefficients of `values` (`[texel][channel]`, in step units) with the columns
/// flagged in `mask` through the predictive RAHT and the others through the plain one, and per
/// column the squared error of the reconstruction (weighted, in squared steps).
fn map_coefficients(
    raht: &Raht,
    values: &[f32],
    channels: usize,
    mask: u8,
) -> Result<(Vec<i32>, Vec<f64>), Error> {
    let n = raht.len();
    let quant = Quantizer::with_step(1.0);
    let mut q = vec![0i32; n * channels];
    let mut err = vec![0.0f64; channels];
    for predictive in [true, false] {
        let cols = mask_columns(channels, mask, predictive);
        if cols.is_empty() {
            continue;
        }
        let k = cols.len();
        let sub: Vec<f32> = values
            .chunks(channels)
            .flat_map(|v| cols.iter().map(|&c| v[c]))
            .collect();
        let mut round = |j: usize, x: f32| {
            let r = quant.quantize(x) as f32;
            err[cols[j]] += f64::from(x - r).powi(2);
            r
        };
        let coeffs = if predictive {
            raht.forward_predictive(&sub, k, &mut round)?
        } else {
            let c = raht.forward(&sub, k)?;
            c.iter()
                .enumerate()
                .map(|(i, &x)| round(i % k, x))
                .collect()
        };
        for (row, dst) in coeffs.chunks(k).zip(q.chunks_mut(channels)) {
            for (&x, &c) in row.iter().zip(&cols) {
                dst[c] = x as i32;
            }
        }
    }
    Ok((q, err))
}

/// A per-texel map already divided by its steps: RAHT, rounded, tree-coded. With
/// `predictive`, each column goes through the predictive RAHT unless the plain one gives a
/// smaller `error + MAP_LAMBDA x bits` (greedy, column by column, each column's stream bytes
/// measured with the others as chosen). Returns the column mask and the stream.
fn code_map(
    raht: &Raht,
    coder: &TreeCoder,
    values: &[f32],
    channels: usize,
    predictive: bool,
) -> Result<(u8, Vec<u8>), Error> {
    let (plain, plain_err) = map_coefficients(raht, values, channels, 0)?;
    if !predictive || raht.is_empty() {
        return Ok((0, coder.encode(&plain)?));
    }
    let all = ((1u16 << channels) - 1) as u8;
    let (mut q, pred_err) = map_coefficients(raht, values, channels, all)?;
    let mut mask = all;
    let mut stream = coder.encode(&q)?;
    for c in 0..channels {
        let mut trial = q.clone();
        for (dst, src) in trial.chunks_mut(channels).zip(plain.chunks(channels)) {
            dst[c] = src[c];
        }
        let bytes = coder.encode(&trial)?;
        let bits = 8.0 * (bytes.len() as f64 - stream.len() as f64);
        if plain_err[c] - pred_err[c] + MAP_LAMBDA * bits < 0.0 {
            mask &= !(1 << c);
            q = trial;
            stream = bytes;
        }
    }
    Ok((mask, stream))
}

/// [`code_map`] for the map `what`, its failure named: the map, and the channel and texel of
/// its largest value in quantizer steps (a value beyond what the tree coder holds comes from a
/// step far too fine for the map, or from parameters gone astray).
fn code_named_map(
    what: &str,
    names: &[&str],
    (raht, coder): (&Raht, &TreeCoder),
    values: &[f32],
    predictive: bool,
) -> Result<(u8, Vec<u8>), Error> {
    let channels = names.len();
    code_map(raht, coder, values, channels, predictive).map_err(|e| {
        let largest = values
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
            .map_or(String::new(), |(i, v)| {
                format!(
                    " (largest: {} at texel {}, {v:.4e} quantizer steps)",
                    names[i % channels],
                    i / channels
                )
            });
        let cause = match e {
            Error::Codec(CodecError::InvalidInput { what }) => what,
            e => e.to_string(),
        };
        Error::Codec(CodecError::InvalidInput {
            what: format!("{what}{largest}: {cause}"),
        })
    })
}

/// Inverse of [`code_map`]: the map in step units.
fn decode_map(
    raht: &Raht,
    coder: &TreeCoder,
    stream: &[u8],
    channels: usize,
    mask: u8,
) -> Result<Vec<f32>, Error> {
    let q = coder.decode(stream)?;
    if mask == 0 {
        let coeffs: Vec<f32> = q.iter().map(|&x| x as f32).collect();
        return Ok(raht.inverse(&coeffs, channels)?);
    }
    let mut out = vec![0.0f32; raht.input_len() * channels];
    for predictive in [true, false] {
        let cols = mask_columns(channels, mask, predictive);
        if cols.is_empty() {
            continue;
        }
        let k = cols.len();
        let sub: Vec<f32> = q
            .chunks(channels)
            .flat_map(|row| cols.iter().map(|&c| row[c] as f32))
            .collect();
        let values = if predictive {
            raht.inverse_predictive(&sub, k)?
        } else {
            raht.inverse(&sub, k)?
        };
        for (row, dst) in values.chunks(k).zip(out.chunks_mut(channels)) {
            for (&x, &c) in row.iter().zip(&cols) {
                dst[c] = x;
            }
        }
    }
    Ok(out)
}

/// Writes a map section's first byte (`grid_bits`, with [`PREDICTIVE_FLAG`] when `mask` is
/// not 0) and, when predictive, the column mask.
fn write_map_header(out: &mut Vec<u8>, grid_bits: u32, mask: u8) {
    if mask == 0 {
        out.push(grid_bits as u8);
    } else {
        out.push(grid_bits as u8 | PREDICTIVE_FLAG);
        out.push(mask);
    }
}

/// A map section's header of `channels` columns: `grid_bits` (1..=21) and the predictive
/// columns' mask (0 when [`PREDICTIVE_FLAG`] is clear).
fn read_map_header(r: &mut ByteReader, section: &str, channels: usize) -> Result<(u32, u8), Error> {
    let b = r.u8("grid bits")?;
    let grid_bits = u32::from(b & !PREDICTIVE_FLAG);
    if !(1..=21).contains(&grid_bits) {
        return Err(Error::corrupt(format!("{section}: {grid_bits} grid bits")));
    }
    if b & PREDICTIVE_FLAG == 0 {
        return Ok((grid_bits, 0));
    }
    let mask = r.u8("predictive columns")?;
    if mask == 0 || u32::from(mask) >> channels != 0 {
        return Err(Error::corrupt(format!(
            "{section}: predictive column mask {mask:#04x} for {channels} columns"
        )));
    }
    Ok((grid_bits, mask))
}

/// A map section's `f32` quantizer step (finite, > 0).
fn read_step(r: &mut ByteReader, section: &str) -> Result<f32, Error> {
    let step = r.f32("step")?;
    if !(step.is_finite() && step > 0.0) {
        return Err(Error::corrupt(format!("{section}: quantizer step {step}")));
    }
    Ok(step)
}

fn param_layout(
    atlas: &Atlas,
    weights: &[f32],
    grid_bits: u32,
) -> Result<(Raht, TreeCoder), Error> {
    map_layout(
        atlas,
        weights,
        grid_bits,
        &[NO_PARENT, 0, 0, NO_PARENT, 3, 3, 3],
    )
}

/// Codes the parameter maps over the surface: per texel the [`PARAM_CHANNELS`] channels, divided
/// by their quantizer steps `steps` (the pipeline's:
/// [`crate::sections::ParamSteps::surface_channel_steps`]), transformed by one RAHT over all texels (weights from
/// [`surface_weights`], normalized to mean 1), rounded and tree-coded.
/// Stream: `u8 grid_bits`, `7 x f32 steps`, then the tree coder's stream.
pub fn encode_params_surface(
    atlas: &Atlas,
    params: &wavetex_reflectance::Parameters,
    weights: &[f32],
    steps: &[f32; PARAM_CHANNELS],
    map: &MapParams,
) -> Result<Vec<u8>, Error> {
    if let Some(s) = steps.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
        return Err(Error::Codec(CodecError::InvalidInput {
            what: format!("parameter steps: {s} is not a positive step"),
        }));
    }
    let (raht, coder) = param_layout(atlas, weights, map.grid_bits)?;
    let nt = atlas.texel_count;
    let mut values = vec![0.0f32; nt * PARAM_CHANNELS];
    for (t, dst) in values.chunks_mut(PARAM_CHANNELS).enumerate() {
        let q = to_opponent(params.kd[t].map(|x| x.max(0.0).sqrt()));
        let s = to_opponent(params.ks[t]);
        let v = [q[0], q[1], q[2], s[0], s[1], s[2], params.sigma[t]];
        for c in 0..PARAM_CHANNELS {
            dst[c] = v[c] / steps[c];
        }
    }
    let (mask, stream) = code_named_map(
        "parameter maps (PARM)",
        &["K_d", "K_d", "K_d", "K_s", "K_s", "K_s", "sigma"],
        (&raht, &coder),
        &values,
        map.predictive,
    )?;
    let mut out = Vec::with_capacity(stream.len() + 2 + 4 * PARAM_CHANNELS);
    write_map_header(&mut out, map.grid_bits, mask);
    for s in steps {
        out.extend_from_slice(&s.to_le_bytes());
    }
    out.extend_from_slice(&stream);
    Ok(out)
}

/// Decodes parameter maps written by [`encode_params_surface`] for the same atlas and weights.
pub fn decode_params_surface(
    atlas: &Atlas,
    data: &[u8],
    weights: &[f32],
) -> Result<wavetex_reflectance::Parameters, Error> {
    let mut r = ByteReader::new(data, "parameter section");
    let (grid_bits, mask) = read_map_header(&mut r, "parameter section", PARAM_CHANNELS)?;
    let mut steps = [0.0f32; PARAM_CHANNELS];
    for s in &mut steps {
        *s = read_step(&mut r, "parameter section")?;
    }
    let (raht, coder) = param_layout(atlas, weights, grid_bits)?;
    let values = decode_map(&raht, &coder, &data[r.position()..], PARAM_CHANNELS, mask)?;
    let nt = atlas.texel_count;
    let mut p = wavetex_reflectance::Parameters {
        kd: vec![[0.0; 3]; nt],
        ks: vec![[0.0; 3]; nt],
        sigma: vec![0.1; nt],
        status: vec![wavetex_reflectance::TexelStatus::Fitted; nt],
        normals: Vec::new(),
        lobe: Default::default(),
    };
    for (t, v) in values.chunks(PARAM_CHANNELS).enumerate() {
        let v: [f32; PARAM_CHANNELS] = std::array::from_fn(|c| v[c] * steps[c]);
        let kd = from_opponent([v[0], v[1], v[2]]);
        p.kd[t] = kd.map(|x| {
            let x = x.max(0.0);
            x * x
        });
        p.ks[t] = from_opponent([v[3], v[4], v[5]]).map(|x| x.max(0.0));
        p.sigma[t] = v[6].max(1e-3);
    }
    Ok(p)
}

/// A tangent frame `(t, b)` of the unit normal `n`, continuous over the surface except at the
/// poles of the `y` axis (the turntable axis of the captures): `t = normalize(y x n)`,
/// `b = n x t`; at a pole the `x` axis stands in for `y`. Encoder, decoder and the exported
/// tangent-space normal maps use the same frame.
pub fn tangent_frame(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let mut t = Vector3::y().cross(n);
    if t.norm_squared() < 1e-12 {
        t = Vector3::x().cross(n);
    }
    let t = t.normalize();
    (t, n.cross(&t))
}

/// Largest slope a normal map codes (about 76 degrees from the mesh normal).
const MAX_SLOPE: f64 = 4.0;

/// The slopes `(a, b)` of `normal` in the tangent frame of the mesh normal `mesh`:
/// `normal` is parallel to `mesh + a t + b b`. Zero when either is degenerate or `normal`
/// faces away from `mesh`.
pub fn normal_slopes(mesh: &Vector3<f64>, normal: &Vector3<f64>) -> [f64; 2] {
    let c = normal.dot(mesh);
    let usable = c > 1e-3 && mesh.norm_squared() > 0.5;
    if !usable {
        return [0.0; 2];
    }
    let (t, b) = tangent_frame(mesh);
    let s = normal / c - mesh;
    [s.dot(&t), s.dot(&b)].map(|x| x.clamp(-MAX_SLOPE, MAX_SLOPE))
}

/// The unit normal with slopes `s` over the mesh normal `mesh` (inverse of [`normal_slopes`]).
pub fn normal_from_slopes(mesh: &Vector3<f64>, s: [f64; 2]) -> Vector3<f64> {
    let usable = mesh.norm_squared() > 0.5;
    if !usable {
        return *mesh;
    }
    let (t, b) = tangent_frame(mesh);
    (mesh + t * s[0] + b * s[1]).normalize()
}

/// Codes a per-texel normal map over the surface (the `NRML` section): per texel the two slopes
/// of the normal over the mesh normal in [`tangent_frame`] ([`normal_slopes`]), divided by `step`,
/// transformed by the same RAHT as the parameter maps, rounded and tree-coded.
/// Stream: `u8 grid_bits`, `f32 step`, then the tree coder's stream.
pub fn encode_normals_surface(
    atlas: &Atlas,
    normals: &[Vector3<f64>],
    weights: &[f32],
    step: f32,
    map: &MapParams,
) -> Result<Vec<u8>, Error> {
    if !(step.is_finite() && step > 0.0) {
        return Err(Error::option(
            "normal_step",
            format!("{step}: must be a positive number"),
        ));
    }
    let nt = atlas.texel_count;
    if normals.len() != nt {
        return Err(Error::Codec(CodecError::InvalidInput {
            what: format!("normal map: {} normals for {nt} texels", normals.len()),
        }));
    }
    let (raht, coder) = map_layout(atlas, weights, map.grid_bits, &[NO_PARENT, 0])?;
    let mesh = atlas.texel_normals();
    let mut values = vec![0.0f32; nt * 2];
    for (t, dst) in values.chunks_mut(2).enumerate() {
        let s = normal_slopes(&mesh[t], &normals[t]);
        dst[0] = (s[0] / f64::from(step)) as f32;
        dst[1] = (s[1] / f64::from(step)) as f32;
    }
    let what = format!("normal map (NRML) at step {step}");
    let (mask, stream) = code_named_map(
        &what,
        &["slope a", "slope b"],
        (&raht, &coder),
        &values,
        map.predictive,
    )?;
    let mut out = Vec::with_capacity(stream.len() + 6);
    write_map_header(&mut out, map.grid_bits, mask);
    out.extend_from_slice(&step.to_le_bytes());
    out.extend_from_slice(&stream);
    Ok(out)
}

/// Decodes a normal map written by [`encode_normals_surface`] for the same atlas and weights:
/// one unit normal per texel.
pub fn decode_normals_surface(
    atlas: &Atlas,
    data: &[u8],
    weights: &[f32],
) -> Result<Vec<Vector3<f64>>, Error> {
    let mut r = ByteReader::new(data, "normal section");
    let (grid_bits, mask) = read_map_header(&mut r, "normal section", 2)?;
    let step = read_step(&mut r, "normal section")?;
    let (raht, coder) = map_layout(atlas, weights, grid_bits, &[NO_PARENT, 0])?;
    let values = decode_map(&raht, &coder, &data[r.position()..], 2, mask)?;
    let mesh = atlas.texel_normals();
    let step = f64::from(step);
    Ok(values
        .chunks(2)
        .zip(mesh)
        .map(|(v, m)| {
            let s = [f64::from(v[0]) * step, f64::from(v[1]) * step].map(|x| {
                if x.is_finite() {
                    x.clamp(-MAX_SLOPE, MAX_SLOPE)
                } else {
                    0.0
                }
            });
            normal_from_slopes(m, s)
        })
        .collect())
}
