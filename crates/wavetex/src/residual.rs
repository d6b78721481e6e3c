//! The residual codec: per-texel-view residuals of one or two components, regrouped into one
//! 3-D block (views x s x s) per patch, component and colour channel, transformed with a 3-D
//! periodization DWT, thinned to the `keep`% largest coefficients over the whole model, quantized
//! and entropy coded per size class.
//!
//! Data flow: [`TexelViews`] (values `[view * n_texels + texel]`) ->
//! [`encode_residual`] -> bytes (the `RESD` section) -> [`decode_residual`] -> [`TexelViews`].
//!
//! Colour: RGB is turned into an orthonormal opponent basis
//! `Y = (R+G+B)/sqrt 3`, `C1 = (R-B)/sqrt 2`, `C2 = (R-2G+B)/sqrt 6` before the transform. The
//! basis is orthonormal, so with an orthogonal wavelet the L2 error of the coefficients is the L2
//! error of the residual and keeping the largest coefficients minimizes it.
//!
//! Stream layout (all little endian): `u32 n_views`, `u8 view_levels`, `u8 components`,
//! `f32 step`, `u32 class_count`, then per class `u32 size`, `u8 spatial_levels`,
//! `u32 n_patches`, `u32 byte_length`, then the classes' coefficient streams in order.
//! Which patches form a class is not stored: the atlas (rebuilt from its own section) orders
//! patches by size, so class `k` is the `k`-th run of equal sizes.

use rayon::prelude::*;
use wavetex_codec::bytes::{ByteReader, ByteWriter};
use wavetex_codec::coeff::CoeffCoder;
use wavetex_codec::quant::Quantizer;
use wavetex_geometry::Atlas;
use wavetex_wavelet::{keep_count, select_largest_pooled, Plan, Wavelet};

use crate::Error;

pub use wavetex_capture::TexelViews;

/// Options of [`encode_residual`].
#[derive(Debug, Clone, PartialEq)]
pub struct ResidualParams {
    /// Wavelet (PyWavelets name).
    pub wavelet: String,
    /// Percentage of coefficients to keep (the paper's alpha, 0..=100).
    pub keep_percent: f64,
    /// Quantizer step as a fraction of the selection threshold (smaller = finer).
    pub step_ratio: f64,
    /// Most levels along the view axis.
    pub max_view_levels: usize,
    /// Most levels along each patch axis.
    pub max_spatial_levels: usize,
    /// Smallest quantizer step (linear radiance units): at high keep the selection threshold
    /// goes to zero, and no finer step is worth bits (1e-4 is a tenth of an 8-bit sRGB code step
    /// even at the steepest part of the curve).
    pub min_step: f32,
}

impl Default for ResidualParams {
    fn default() -> Self {
        Self {
            wavelet: "db4".into(),
            keep_percent: 2.0,
            step_ratio: 1.0,
            max_view_levels: 3,
            max_spatial_levels: 2,
            min_step: 1e-4,
        }
    }
}

/// Figures of one residual encoding.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ResidualStats {
    /// Total coefficients (all blocks).
    pub coefficients: usize,
    /// Coefficients kept (nonzero after quantization).
    pub kept: usize,
    /// Stream bytes.
    pub bytes: usize,
    /// Quantizer step.
    pub step: f32,
    /// Levels along the view axis.
    pub view_levels: usize,
}

const OPP: [[f32; 3]; 3] = [
    [0.577_350_26, 0.577_350_26, 0.577_350_26],
    [0.707_106_77, 0.0, -0.707_106_77],
    [0.408_248_3, -0.816_496_6, 0.408_248_3],
];

pub(crate) fn to_opponent(c: [f32; 3]) -> [f32; 3] {
    std::array::from_fn(|k| OPP[k][0] * c[0] + OPP[k][1] * c[1] + OPP[k][2] * c[2])
}

pub(crate) fn from_opponent(o: [f32; 3]) -> [f32; 3] {
    std::array::from_fn(|c| OPP[0][c] * o[0] + OPP[1][c] * o[1] + OPP[2][c] * o[2])
}

/// Dyadic levels usable on an axis of length `n` (periodization needs `n` divisible by `2^L`).
pub fn dyadic_levels(n: usize, max: usize) -> usize {
    if n == 0 {
        return 0;
    }
    (n.trailing_zeros() as usize).min(max)
}

/// A size class: consecutive patches of one size (the unit of the `PARM` and `RESD` streams).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Class {
    /// Patch side.
    pub(crate) size: usize,
    /// Index of its first patch in the atlas.
    pub(crate) first_patch: usize,
    /// Number of patches.
    pub(crate) n_patches: usize,
}

/// The size classes of `atlas`: its runs of consecutive patches of equal size, in atlas order.
pub(crate) fn classes(atlas: &Atlas) -> Vec<Class> {
    let mut out: Vec<Class> = Vec::new();
    for (p, patch) in atlas.patches.iter().enumerate() {
        let s = patch.size as usize;
        match out.last_mut() {
            Some(c) if c.size == s && c.first_patch + c.n_patches == p => c.n_patches += 1,
            _ => out.push(Class {
                size: s,
                first_patch: p,
                n_patches: 1,
            }),
        }
    }
    out
}

/// Blocks of one class: `[patch][component][channel][view][row][col]`.
pub(crate) fn gather_class(atlas: &Atlas, class: &Class, comps: &[&TexelViews]) -> Vec<f32> {
    let s2 = class.size * class.size;
    let nv = comps[0].n_views;
    let block = nv * s2;
    let per_patch = comps.len() * 3 * block;
    let mut out = vec![0.0f32; class.n_patches * per_patch];
    out.par_chunks_mut(per_patch)
        .enumerate()
        .for_each(|(i, dst)| {
            let patch = &atlas.patches[class.first_patch + i];
            for (k, comp) in comps.iter().enumerate() {
                for v in 0..nv {
                    let row = comp.view(v);
                    for t in 0..s2 {
                        let o = to_opponent(row[patch.first_texel + t]);
                        for (ch, &val) in o.iter().enumerate() {
                            dst[(k * 3 + ch) * block + v * s2 + t] = val;
                        }
                    }
                }
            }
        });
    out
}

pub(crate) fn scatter_class(
    atlas: &Atlas,
    class: &Class,
    blocks: &[f32],
    comps: &mut [TexelViews],
) {
    let s2 = class.size * class.size;
    let nv = comps[0].n_views;
    let block = nv * s2;
    let per_patch = comps.len() * 3 * block;
    for (i, src) in blocks.chunks(per_patch).enumerate() {
        let patch = &atlas.patches[class.first_patch + i];
        for (k, comp) in comps.iter_mut().enumerate() {
            let nt = comp.n_texels;
            for v in 0..nv {
                for t in 0..s2 {
                    let o = std::array::from_fn(|ch| src[(k * 3 + ch) * block + v * s2 + t]);
                    comp.data[v * nt + patch.first_texel + t] = from_opponent(o);
                }
            }
        }
    }
}

fn plan_for(
    w: &Wavelet,
    nv: usize,
    size: usize,
    view_levels: usize,
    spatial: usize,
) -> Result<Plan<f32>, Error> {
    Ok(Plan::<f32>::new(
        w,
        &[nv, size, size],
        &[view_levels, spatial, spatial],
    )?)
}

/// Encodes the residual components `comps` (1 or 2, same shape) of the texels of `atlas`.
pub fn encode_residual(
    atlas: &Atlas,
    comps: &[&TexelViews],
    params: &ResidualParams,
) -> Result<(Vec<u8>, ResidualStats), Error> {
    let nv = comps[0].n_views;
    let wavelet = Wavelet::from_name(&params.wavelet)?;
    let view_levels = dyadic_levels(nv, params.max_view_levels);
    let classes = classes(atlas);
    // Forward transforms, class by class.
    let mut coeffs: Vec<Vec<f32>> = Vec::with_capacity(classes.len());
    let mut plans = Vec::with_capacity(classes.len());
    for c in &classes {
        let spatial = dyadic_levels(c.size, params.max_spatial_levels);
        let plan = plan_for(&wavelet, nv, c.size, view_levels, spatial)?;
        let mut blocks = gather_class(atlas, c, comps);
        plan.forward_batch(&mut blocks)?;
        coeffs.push(blocks);
        plans.push((plan, spatial));
    }
    // One selection over the whole model: the keep% largest magnitudes.
    let total: usize = coeffs.iter().map(Vec::len).sum();
    let k = keep_count(params.keep_percent / 100.0, total);
    let pooled: Vec<f32> = coeffs.iter().flatten().copied().collect();
    let sel = select_largest_pooled(&pooled, k);
    drop(pooled);
    let threshold = if sel.is_empty() {
        1.0
    } else {
        sel.threshold as f32
    };
    let step = (threshold * params.step_ratio as f32).max(params.min_step);
    let quant = Quantizer::with_step(step);
    let mut keep = vec![false; total];
    for &i in &sel.indices {
        keep[i] = true;
    }
    let mut w = ByteWriter::default();
    w.u32(nv as u32);
    w.u8(view_levels as u8);
    w.u8(comps.len() as u8);
    w.f32(quant.step);
    w.u32(classes.len() as u32);
    let mut streams = Vec::with_capacity(classes.len());
    let mut offset = 0usize;
    let mut kept = 0usize;
    for (c, (blocks, (plan, spatial))) in classes.iter().zip(coeffs.iter().zip(&plans)) {
        let q: Vec<i32> = blocks
            .iter()
            .zip(&keep[offset..offset + blocks.len()])
            .map(|(&v, &k)| if k { quant.quantize(v) } else { 0 })
            .collect();
        offset += blocks.len();
        kept += q.iter().filter(|&&x| x != 0).count();
        let coder = CoeffCoder::new(plan.shape(), &plan.band_map()?)?;
        let bytes = coder.encode(&q)?;
        w.u32(c.size as u32);
        w.u8(*spatial as u8);
        w.u32(c.n_patches as u32);
        w.u32(bytes.len() as u32);
        streams.push(bytes);
    }
    for s in streams {
        w.0.extend_from_slice(&s);
    }
    let stats = ResidualStats {
        coefficients: total,
        kept,
        bytes: w.0.len(),
        step: quant.step,
        view_levels,
    };
    Ok((w.0, stats))
}

/// Checks the fields both residual layouts' headers share: 1 or 2 components and a finite,
/// positive quantizer step.
pub(crate) fn check_header(n_comp: usize, step: f32) -> Result<(), Error> {
    if !(1..=2).contains(&n_comp) {
        return Err(Error::corrupt(format!(
            "residual section: {n_comp} components (expected 1 or 2)"
        )));
    }
    if !(step.is_finite() && step > 0.0) {
        return Err(Error::corrupt(format!(
            "residual section: quantizer step {step}"
        )));
    }
    Ok(())
}

/// Decodes a residual stream written by [`encode_residual`] for the same atlas, whose header
/// must declare `expected_views` views (the decoder knows them from the conditions section;
/// checked before anything is allocated).
pub fn decode_residual(
    atlas: &Atlas,
    data: &[u8],
    wavelet: &str,
    expected_views: usize,
) -> Result<Vec<TexelViews>, Error> {
    let wavelet = Wavelet::from_name(wavelet)?;
    let mut r = ByteReader::new(data, "residual section");
    let nv = r.u32("views")? as usize;
    let view_levels = r.u8("view levels")? as usize;
    let n_comp = r.u8("components")? as usize;
    let step = r.f32("step")?;
    let n_classes = r.u32("class count")? as usize;
    check_header(n_comp, step)?;
    if nv != expected_views || view_levels > 16 {
        return Err(Error::corrupt(format!(
            "residual section: {nv} views, {view_levels} levels"
        )));
    }
    let classes = classes(atlas);
    if n_classes != classes.len() {
        return Err(Error::corrupt(format!(
            "residual section: {n_classes} size classes, the atlas has {}",
            classes.len()
        )));
    }
    let mut heads = Vec::with_capacity(n_classes);
    for c in &classes {
        let size = r.u32("")? as usize;
        let spatial = r.u8("")? as usize;
        let n_patches = r.u32("")? as usize;
        let len = r.u32("")? as usize;
        if size != c.size || n_patches != c.n_patches {
            return Err(Error::corrupt(format!(
                "residual section: class of size {size} x {n_patches} patches, atlas has {} x {}",
                c.size, c.n_patches
            )));
        }
        heads.push((spatial, len));
    }
    let quant = Quantizer::with_step(step);
    let mut comps: Vec<TexelViews> = (0..n_comp)
        .map(|_| TexelViews::zeros(nv, atlas.texel_count))
        .collect();
    for (c, (spatial, len)) in classes.iter().zip(heads) {
        let plan = plan_for(&wavelet, nv, c.size, view_levels, spatial)?;
        let coder = CoeffCoder::new(plan.shape(), &plan.band_map()?)?;
        let bytes = r.take(len, "")?;
        let n_blocks = c.n_patches * n_comp * 3;
        let q = coder.decode(bytes, n_blocks)?;
        let mut blocks: Vec<f32> = q.iter().map(|&x| quant.dequantize(x)).collect();
        plan.inverse_batch(&mut blocks)?;
        scatter_class(atlas, c, &blocks, &mut comps);
    }
    Ok(comps)
}
