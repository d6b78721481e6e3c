//! The surface residual reconstructed view by view, for the texels a renderer asks for: what
//! `render`, `view`, `inspect` and `export` decode instead of the whole residual.
//!
//! [`CodedResidual::decode`] reads the `RESD` section (layout `surface`) as far as its entropy
//! coding: the nonzero quantized coefficients, column by column
//! ([`wavetex_codec::tree::TreeCoder::decode_sparse`]), which take memory in proportion to the
//! file, not to texels x views. A view is then reconstructed when it is asked for
//! ([`ResidualViews::view`]):
//!
//! 1. the view-axis coefficients whose synthesis functions reach that view (`support`: about a
//!    fifth of them for 36 views and `db4` at two levels) are the only columns taken;
//! 2. each goes through the inverse surface transform for the texels asked for alone
//!    ([`wavetex_wavelet::Raht::inverse_masked`]: merges that hold none of them are skipped);
//! 3. per texel the view axis is inverted with the other coefficients at zero, which leaves the
//!    asked view's value exactly as a whole decode computes it (the zeroed coefficients do not
//!    reach it);
//! 4. in the display domain, the value is taken back to linear radiance against the model under
//!    that one captured condition ([`crate::display::reference_texels`]).
//!
//! Each step does the same arithmetic on the same values as [`crate::surface::decode_surface`]
//! followed by [`crate::display::from_display`], so a view comes out bit for bit as the whole
//! decode has it (`tests/on_demand.rs`). The last few views are kept ([`CACHED_VIEWS`]), with
//! the texels reconstructed so far and their reference: a renderer blending two captured views,
//! frame after frame of an orbit, asks for the same ones again, and for a few more texels as the
//! object turns, which are all that is then reconstructed.

use std::borrow::Cow;
use std::sync::Mutex;

use rayon::prelude::*;
use wavetex_codec::quant::Quantizer;
use wavetex_codec::tree::SparseColumns;
use wavetex_codec::Limits;
use wavetex_geometry::Atlas;
use wavetex_render::{ModelParts, ResidualViews};

use crate::display::{from_display, reference_texels, Shadows};
use crate::residual::{from_opponent, TexelViews};
use crate::surface::{read_header, Layout, SurfaceHeader};
use crate::Error;

/// Most views a model may have for its residual to be reconstructed on demand: the view axis's
/// synthesis functions are found from one inverse transform per view coefficient, `views^2`
/// values. Above it the residual is decoded whole.
pub const MAX_ON_DEMAND_VIEWS: usize = 2048;

/// Views (with their texel flags) kept after reconstruction.
pub const CACHED_VIEWS: usize = 4;

/// Columns taken through the inverse surface transform at once (bounds its buffers).
const COLUMN_GROUP: usize = 24;

/// Texels whose view axes are inverted in one batch.
const TEXEL_CHUNK: usize = 256;

/// Peak bytes per atlas texel that an on-demand residual holds or uses while reconstructing a
/// view, besides its columns: the surface transform's tree and the coder's shape (about 50),
/// two decoding columns (8), the inverse transform's three buffers of `COLUMN_GROUP` columns
/// (288), the reference's model shading (24), the kept views with their references and flags
/// ([`CACHED_VIEWS`] x 25), and the copy handed out (12).
pub const ON_DEMAND_BYTES_PER_TEXEL: u64 = 512;
// 50 + 8 + 288 + 24 + 4 x 25 + 12 = 482.

/// Bytes per nonzero coefficient held (row and value).
const BYTES_PER_NONZERO: u64 = 8;

/// How a display-domain residual goes back to linear radiance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisplayParams {
    /// Shadow map resolution of the reference values.
    pub shadow_resolution: u32,
    /// The pedestal `p` of `g(m + p + r) - g(m + p)`.
    pub pedestal: f32,
}

/// A reconstructed view: its values for the texels flagged (all without flags), and the
/// display domain's reference under its condition (computed once: a shadow map and the model's
/// shading), so that texels asked for later are added without recomputing it.
struct Cached {
    comp: usize,
    view: usize,
    texels: Option<Vec<bool>>,
    values: Vec<[f32; 3]>,
    reference: Option<TexelViews>,
}

/// A surface-layout residual held as its quantized coefficients; views are reconstructed when
/// asked for (see the module documentation).
pub struct CodedResidual {
    lay: Layout,
    quant: Quantizer,
    coeffs: SparseColumns,
    /// Per view: the view-axis coefficients whose synthesis reaches it, increasing.
    support: Vec<Vec<u32>>,
    display: Option<DisplayParams>,
    texels: usize,
    reserved: u64,
    cache: Mutex<Vec<Cached>>,
}

impl std::fmt::Debug for CodedResidual {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CodedResidual")
            .field("views", &self.lay.nv)
            .field("components", &self.lay.n_comp)
            .field("texels", &self.texels)
            .field("nonzeros", &self.coeffs.nonzeros())
            .field("display", &self.display)
            .finish()
    }
}

/// The per-view supports of the view axis's synthesis: view coefficient `j` reaches view `v`
/// when the inverse transform of the unit vector `e_j` is nonzero at `v`.
fn view_supports(lay: &Layout) -> Result<Vec<Vec<u32>>, Error> {
    let nv = lay.nv;
    let Some(plan) = &lay.plan else {
        return Ok((0..nv as u32).map(|v| vec![v]).collect());
    };
    let mut basis = vec![0.0f32; nv * nv];
    for j in 0..nv {
        basis[j * nv + j] = 1.0;
    }
    plan.inverse_batch(&mut basis)?;
    Ok((0..nv)
        .map(|v| {
            (0..nv as u32)
                .filter(|&j| basis[j as usize * nv + v] != 0.0)
                .collect()
        })
        .collect())
}

impl CodedResidual {
    /// Whether a model of `views` views can have its residual reconstructed on demand.
    pub fn supports_views(views: usize) -> bool {
        views <= MAX_ON_DEMAND_VIEWS
    }

    /// Reads a `RESD` section of layout `surface` for `atlas` and the surface weights `weights`
    /// as far as its nonzero coefficients. The memory this takes and a view's reconstruction
    /// will take is reserved from `budget` first: the coefficients at most 8 bytes per sign bit
    /// the section can hold, the per-view buffers from the largest support.
    pub fn decode(
        atlas: &Atlas,
        data: &[u8],
        weights: &[f32],
        wavelet: &str,
        expected_views: usize,
        display: Option<DisplayParams>,
        budget: &mut Limits,
    ) -> Result<CodedResidual, Error> {
        if !Self::supports_views(expected_views) {
            return Err(Error::corrupt(format!(
                "on-demand residual: {expected_views} views, at most {MAX_ON_DEMAND_VIEWS}"
            )));
        }
        if display.is_some() && data.get(5).is_some_and(|&n| n != 1) {
            return Err(Error::corrupt(
                "residual_domain srgb codes the unfiltered residual only",
            ));
        }
        let SurfaceHeader {
            lay,
            step,
            stream_start,
        } = read_header(atlas, data, weights, wavelet, expected_views)?;
        let nv = lay.nv as u64;
        let stream = &data[stream_start..];
        let nonzeros = (stream.len() as u64).saturating_add(8).saturating_mul(8);
        let held = nonzeros
            .saturating_mul(BYTES_PER_NONZERO)
            .saturating_add(nv.saturating_mul(nv).saturating_mul(4));
        budget.reserve(
            format!("the residual's coefficients ({} bytes coded)", stream.len()),
            held,
        )?;
        let support = view_supports(&lay)?;
        let widest = support.iter().map(Vec::len).max().unwrap_or(0) as u64;
        let per_view = (atlas.texel_count as u64).saturating_mul(3 * 4 * widest);
        budget.reserve(
            format!("a view's reconstruction ({widest} view coefficients of 3 channels)"),
            per_view,
        )?;
        let coeffs = lay.coder()?.decode_sparse(stream)?;
        Ok(CodedResidual {
            lay,
            quant: Quantizer::with_step(step),
            coeffs,
            support,
            display,
            texels: atlas.texel_count,
            reserved: held.saturating_add(per_view),
            cache: Mutex::new(Vec::new()),
        })
    }

    /// Residual components.
    pub fn components(&self) -> usize {
        self.lay.n_comp
    }

    /// Captured views.
    pub fn views(&self) -> usize {
        self.lay.nv
    }

    /// Bytes this residual reserved from the decode's budget (its coefficients, at most, and a
    /// view's reconstruction), besides [`crate::model::on_demand_decode_estimate`].
    pub fn reserved_bytes(&self) -> u64 {
        self.reserved
    }

    /// Nonzero coefficients held.
    pub fn nonzeros(&self) -> usize {
        self.coeffs.nonzeros()
    }

    /// Drops the kept views (the next request reconstructs again: for benchmarks).
    pub fn forget_views(&self) {
        self.cache.lock().unwrap_or_else(|e| e.into_inner()).clear();
    }

    /// The view-axis coefficients a reconstruction of `view` takes.
    pub fn support(&self, view: usize) -> &[u32] {
        &self.support[view]
    }

    /// Every view of every component, as [`crate::surface::decode_surface`] gives them (after
    /// [`crate::display::from_display`] in the display domain): for tests and tools.
    pub fn decode_all(&self, model: &ModelParts<'_>) -> Vec<TexelViews> {
        (0..self.lay.n_comp)
            .map(|k| {
                let mut out = TexelViews::zeros(self.lay.nv, self.texels);
                for v in 0..self.lay.nv {
                    let vals = self.reconstruct(model, k, v, None, &mut None);
                    out.data[v * self.texels..(v + 1) * self.texels].copy_from_slice(&vals);
                }
                out
            })
            .collect()
    }

    /// The values of component `comp` in `view` for the texels flagged (all without flags; the
    /// others are 0). `reference` is the display domain's reference under the view's condition,
    /// computed here when still `None`.
    fn reconstruct(
        &self,
        model: &ModelParts<'_>,
        comp: usize,
        view: usize,
        texels: Option<&[bool]>,
        reference: &mut Option<TexelViews>,
    ) -> Vec<[f32; 3]> {
        let nt = self.texels;
        let nv = self.lay.nv;
        let support = &self.support[view];
        let columns: Vec<usize> = (0..3)
            .flat_map(|ch| {
                support
                    .iter()
                    .map(move |&j| (comp * 3 + ch) * nv + j as usize)
            })
            .collect();
        let m = columns.len();
        // The texels to reconstruct, and their row in the buffers below.
        let targets: Vec<usize> = match texels {
            Some(f) => (0..nt).filter(|&t| f[t]).collect(),
            None => (0..nt).collect(),
        };
        let mask = texels.map(|f| {
            self.lay
                .raht
                .mask(f)
                .expect("one flag per texel of the model")
        });
        // Per target texel, the taken columns after the inverse surface transform:
        // [i * m + column].
        let mut surface = vec![0.0f32; targets.len() * m];
        let rows = self.lay.raht.len();
        for (g, group) in columns.chunks(COLUMN_GROUP).enumerate() {
            let w = group.len();
            let mut coeffs = vec![0.0f32; rows * w];
            for (i, &c) in group.iter().enumerate() {
                let (r, q) = self.coeffs.column(c);
                for (&r, &q) in r.iter().zip(q) {
                    coeffs[r as usize * w + i] = self.quant.dequantize(q);
                }
            }
            let inv = match &mask {
                Some(mask) => self.lay.raht.inverse_with_mask(&coeffs, w, mask),
                None => self.lay.raht.inverse(&coeffs, w),
            }
            .expect("the coefficient buffer has the tree's shape");
            drop(coeffs);
            let base = g * COLUMN_GROUP;
            for (i, &t) in targets.iter().enumerate() {
                surface[i * m + base..i * m + base + w].copy_from_slice(&inv[t * w..(t + 1) * w]);
            }
        }
        // Per target texel, its three view axes with the taken coefficients alone, inverted.
        let k = support.len();
        let values: Vec<[f32; 3]> = targets
            .par_chunks(TEXEL_CHUNK)
            .enumerate()
            .flat_map_iter(|(c, chunk)| {
                let i0 = c * TEXEL_CHUNK;
                let mut signals = vec![0.0f32; chunk.len() * 3 * nv];
                for i in 0..chunk.len() {
                    for ch in 0..3 {
                        let sig = &mut signals[(i * 3 + ch) * nv..(i * 3 + ch + 1) * nv];
                        for (n, &j) in support.iter().enumerate() {
                            sig[j as usize] = surface[(i0 + i) * m + ch * k + n];
                        }
                    }
                }
                if let Some(plan) = &self.lay.plan {
                    plan.inverse_batch(&mut signals)
                        .expect("signals are whole view axes");
                }
                (0..chunk.len())
                    .map(|i| {
                        from_opponent(std::array::from_fn(|ch| signals[(i * 3 + ch) * nv + view]))
                    })
                    .collect::<Vec<_>>()
            })
            .collect();
        drop(surface);
        let mut out = vec![[0.0f32; 3]; nt];
        for (&t, v) in targets.iter().zip(values) {
            out[t] = v;
        }
        if let Some(d) = self.display {
            let reference = reference.get_or_insert_with(|| {
                reference_texels(
                    model.mesh,
                    model.atlas,
                    model.params,
                    &model.conditions[view..view + 1],
                    Shadows::Compute(d.shadow_resolution),
                )
            });
            let mut one = TexelViews {
                n_views: 1,
                n_texels: nt,
                data: out,
            };
            from_display(&mut one, reference, d.pedestal);
            out = one.data;
            if let Some(f) = texels {
                for (px, &keep) in out.iter_mut().zip(f) {
                    if !keep {
                        *px = [0.0; 3];
                    }
                }
            }
        }
        out
    }
}

impl ResidualViews for CodedResidual {
    fn components(&self) -> usize {
        self.lay.n_comp
    }

    fn view(
        &self,
        model: &ModelParts<'_>,
        comp: usize,
        view: usize,
        texels: Option<&[bool]>,
    ) -> Cow<'_, [[f32; 3]]> {
        let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        let found = cache.iter().position(|c| c.comp == comp && c.view == view);
        let mut entry = match found {
            Some(i) => {
                let c = &cache[i];
                let covered = match (&c.texels, texels) {
                    (None, _) => true,
                    (Some(_), None) => false,
                    (Some(h), Some(want)) => h.iter().zip(want).all(|(&h, &w)| h || !w),
                };
                if covered {
                    return Cow::Owned(c.values.clone());
                }
                cache.remove(i)
            }
            None => Cached {
                comp,
                view,
                texels: Some(vec![false; self.texels]),
                values: vec![[0.0; 3]; self.texels],
                reference: None,
            },
        };
        drop(cache);
        // Reconstruct the texels asked for that the entry lacks, and add them to it.
        let missing: Option<Vec<bool>> = match (&entry.texels, texels) {
            (Some(h), Some(want)) => Some(h.iter().zip(want).map(|(&h, &w)| w && !h).collect()),
            _ => None,
        };
        let values = self.reconstruct(model, comp, view, missing.as_deref(), &mut entry.reference);
        match (&missing, &mut entry.texels) {
            (Some(m), Some(have)) => {
                for ((v, h), (&new, &add)) in entry
                    .values
                    .iter_mut()
                    .zip(have.iter_mut())
                    .zip(values.iter().zip(m))
                {
                    if add {
                        *v = new;
                        *h = true;
                    }
                }
            }
            _ => {
                entry.values = values;
                entry.texels = None;
            }
        }
        let out = Cow::Owned(entry.values.clone());
        let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        cache.retain(|c| !(c.comp == comp && c.view == view));
        if cache.len() >= CACHED_VIEWS {
            cache.remove(0);
        }
        cache.push(entry);
        out
    }
}
