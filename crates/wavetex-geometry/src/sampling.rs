//! The linear operator from atlas texel values to a view's pixels.
//!
//! [`SampleMatrix::build`] makes a CSR sparse matrix with one row per pixel (row-major,
//! `width * height` rows). For every covered sub-sample of the pixel it adds the bilinear weights
//! of the 4 texel centres around the sample's patch coordinates (indices clamped at the patch
//! edges; texels of another triangle count only across a joined diagonal; the rest dropped and
//! the weights renormalised; if none is left, the nearest texel of the sample's own triangle),
//! each times `1 / n_sub`. A row therefore sums to the pixel's coverage and a rendered pixel is
//! `sum w * texel + (1 - coverage) * background`.
//!
//! Also here: [`bilinear_gather`] (the plain unwrapping baseline: sample the image at each
//! texel's projection) and [`visible_texels`] (per-view texel visibility).

use rayon::prelude::*;

use crate::atlas::{bary_to_uv, Atlas, TriSlot};
use crate::camera::Camera;
use crate::fastmath::floor;
use crate::raster::{is_visible_with, Raster};

/// Relative depth tolerance of [`visible_texels`].
pub const VISIBILITY_EPS: f64 = 1e-3;

/// Sparse pixels-by-texels matrix in CSR form.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleMatrix {
    width: u32,
    height: u32,
    offsets: Vec<usize>,
    texels: Vec<u32>,
    weights: Vec<f32>,
    coverage: Vec<f32>,
}

impl SampleMatrix {
    /// Builds the matrix for `raster` (rasterized from the atlas's mesh).
    pub fn build(atlas: &Atlas, raster: &Raster) -> SampleMatrix {
        let (w, h) = (raster.width(), raster.height());
        let spp = raster.samples_per_pixel();
        let inv = 1.0 / spp as f64;
        let rows: Vec<(Vec<u32>, Vec<f32>, Vec<f32>)> = (0..h)
            .into_par_iter()
            .map(|y| {
                let mut tex = Vec::new();
                let mut wts = Vec::new();
                let mut cov = Vec::with_capacity(w as usize);
                let mut acc: Vec<(u32, f64)> = Vec::with_capacity(4 * spp);
                for x in 0..w {
                    acc.clear();
                    let mut hits = 0usize;
                    for s in raster.samples(x, y) {
                        if !s.is_hit() || s.tri as usize >= atlas.triangle_count() {
                            continue;
                        }
                        hits += 1;
                        let b = s.bary.map(|v| v as f64);
                        sample_weights(atlas, s.tri, b, inv, &mut acc);
                    }
                    acc.sort_unstable_by_key(|e| e.0);
                    let mut k = 0;
                    while k < acc.len() {
                        let t = acc[k].0;
                        let mut sum = 0.0;
                        while k < acc.len() && acc[k].0 == t {
                            sum += acc[k].1;
                            k += 1;
                        }
                        tex.push(t);
                        wts.push(sum as f32);
                    }
                    tex.push(u32::MAX); // row separator, removed below
                    wts.push(0.0);
                    cov.push(hits as f32 / spp as f32);
                }
                (tex, wts, cov)
            })
            .collect();
        let mut offsets = Vec::with_capacity(w as usize * h as usize + 1);
        offsets.push(0);
        let mut texels = Vec::new();
        let mut weights = Vec::new();
        let mut coverage = Vec::with_capacity(w as usize * h as usize);
        for (tex, wts, cov) in rows {
            for (t, wt) in tex.into_iter().zip(wts) {
                if t == u32::MAX {
                    offsets.push(texels.len());
                } else {
                    texels.push(t);
                    weights.push(wt);
                }
            }
            coverage.extend(cov);
        }
        SampleMatrix {
            width: w,
            height: h,
            offsets,
            texels,
            weights,
            coverage,
        }
    }

    /// Number of rows (`width * height`).
    pub fn rows(&self) -> usize {
        self.offsets.len() - 1
    }
    /// Image width.
    pub fn width(&self) -> u32 {
        self.width
    }
    /// Image height.
    pub fn height(&self) -> u32 {
        self.height
    }
    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.texels.len()
    }
    /// Heap bytes the matrix holds.
    pub fn heap_bytes(&self) -> usize {
        self.offsets.len() * std::mem::size_of::<usize>()
            + self.texels.len() * 4
            + self.weights.len() * 4
            + self.coverage.len() * 4
    }
    /// Fraction of pixel `pixel`'s sub-samples that hit the mesh (equals the row sum).
    pub fn coverage(&self, pixel: usize) -> f32 {
        self.coverage[pixel]
    }
    /// Texel indices and weights of row `pixel`.
    pub fn row(&self, pixel: usize) -> (&[u32], &[f32]) {
        let (a, b) = (self.offsets[pixel], self.offsets[pixel + 1]);
        (&self.texels[a..b], &self.weights[a..b])
    }
    /// `out[p] = sum_k w_pk * texels[k]` for every pixel (background not added).
    pub fn apply(&self, texels: &[[f32; 3]], out: &mut [[f32; 3]]) {
        out.par_iter_mut().enumerate().for_each(|(p, o)| {
            let (idx, w) = self.row(p);
            let mut acc = [0.0f32; 3];
            for (&t, &wt) in idx.iter().zip(w) {
                let v = texels[t as usize];
                acc[0] += wt * v[0];
                acc[1] += wt * v[1];
                acc[2] += wt * v[2];
            }
            *o = acc;
        });
    }
    /// `out[k] = sum_p w_pk * pixels[p]` (the transpose; `out` is overwritten).
    pub fn apply_transpose(&self, pixels: &[[f32; 3]], out: &mut [[f32; 3]]) {
        out.iter_mut().for_each(|o| *o = [0.0; 3]);
        for (p, px) in pixels.iter().enumerate().take(self.rows()) {
            let (idx, w) = self.row(p);
            for (&t, &wt) in idx.iter().zip(w) {
                let o = &mut out[t as usize];
                o[0] += wt * px[0];
                o[1] += wt * px[1];
                o[2] += wt * px[2];
            }
        }
    }
}

/// Renders texel values straight into pixels: the same weights as [`SampleMatrix::build`]
/// followed by [`SampleMatrix::apply`], without storing the matrix (for display, where each view
/// is drawn once; about a third faster). Returns the premultiplied colours and the coverage of
/// every pixel, row-major.
pub fn texels_to_pixels(
    atlas: &Atlas,
    raster: &Raster,
    texels: &[[f32; 3]],
) -> (Vec<[f32; 3]>, Vec<f32>) {
    let (w, h) = (raster.width() as usize, raster.height() as usize);
    let spp = raster.samples_per_pixel();
    let inv = 1.0 / spp as f64;
    let mut rgb = vec![[0.0f32; 3]; w * h];
    let mut cov = vec![0.0f32; w * h];
    if w == 0 {
        return (rgb, cov);
    }
    let (tris, barys) = (raster.triangles(), raster.barycentrics());
    let n_tris = atlas.triangle_count();
    // Rows written in place (no per-row vectors to gather): the same samples in the same order,
    // so the same sums as per-pixel accumulation.
    rgb.par_chunks_mut(w)
        .zip(cov.par_chunks_mut(w))
        .enumerate()
        .for_each(|(y, (rgb_row, cov_row))| {
            let row0 = y * w * spp;
            for x in 0..w {
                let first = row0 + x * spp;
                let mut px = [0.0f64; 3];
                let mut hits = 0usize;
                for s in first..first + spp {
                    let tri = tris[s];
                    if tri == u32::MAX || tri as usize >= n_tris {
                        continue;
                    }
                    hits += 1;
                    let (taps, k) = sample_taps(atlas, tri, barys[s].map(|v| v as f64), inv);
                    for &(t, wt) in &taps[..k] {
                        if let Some(v) = texels.get(t as usize) {
                            for c in 0..3 {
                                px[c] += wt * f64::from(v[c]);
                            }
                        }
                    }
                }
                rgb_row[x] = px.map(|v| v as f32);
                cov_row[x] = hits as f32 / spp as f32;
            }
        });
    (rgb, cov)
}

/// Per texel of `atlas`: whether it belongs to a patch that one of `raster`'s samples hits (the
/// only texels [`texels_to_pixels`] reads for that raster: a sample reads texels of its own
/// triangle's patch alone).
pub fn rendered_texels(atlas: &Atlas, raster: &Raster) -> Vec<bool> {
    let mut tri_seen = vec![false; atlas.triangle_count()];
    for y in 0..raster.height() {
        for x in 0..raster.width() {
            for s in raster.samples(x, y) {
                if s.is_hit() {
                    if let Some(f) = tri_seen.get_mut(s.tri as usize) {
                        *f = true;
                    }
                }
            }
        }
    }
    texels_of_triangles(atlas, &tri_seen)
}

/// Per texel of `atlas`: whether its patch holds a triangle flagged in `tri_seen`.
pub(crate) fn texels_of_triangles(atlas: &Atlas, tri_seen: &[bool]) -> Vec<bool> {
    let mut out = vec![false; atlas.texel_count];
    for p in &atlas.patches {
        if p.tris
            .iter()
            .any(|&t| tri_seen.get(t as usize) == Some(&true))
        {
            let n = p.size as usize * p.size as usize;
            out[p.first_texel..p.first_texel + n].fill(true);
        }
    }
    out
}

/// Appends the bilinear weights (times `scale`) of one sample on triangle `tri` at barycentrics
/// `b`.
fn sample_weights(atlas: &Atlas, tri: u32, b: [f64; 3], scale: f64, acc: &mut Vec<(u32, f64)>) {
    let (taps, k) = sample_taps(atlas, tri, b, scale);
    acc.extend_from_slice(&taps[..k]);
}

/// The bilinear taps (texel, weight times `scale`) of one sample on triangle `tri` at
/// barycentrics `b`, and how many of the four are used: the texels of the sample's own triangle
/// (or its joined partner) among the four nearest, renormalized; when none is, the triangle's
/// nearest texel alone.
#[inline]
pub(crate) fn sample_taps(
    atlas: &Atlas,
    tri: u32,
    b: [f64; 3],
    scale: f64,
) -> ([(u32, f64); 4], usize) {
    let slot = *atlas.triangle_slot(tri as usize);
    let (u, v) = bary_to_uv(&slot, b);
    uv_taps(atlas, &PatchOf::in_slot(atlas, tri, &slot), u, v, scale)
}

/// A triangle's place in its patch, for [`uv_taps`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct PatchOf {
    pub(crate) tri: u32,
    /// The joined partner triangle (`u32::MAX`: none).
    pub(crate) partner: u32,
    pub(crate) patch: crate::atlas::Patch,
}

impl PatchOf {
    /// Triangle `tri` of `atlas`.
    #[inline]
    pub(crate) fn new(atlas: &Atlas, tri: u32) -> PatchOf {
        Self::in_slot(atlas, tri, atlas.triangle_slot(tri as usize))
    }

    /// Triangle `tri`, whose slot `slot` the caller has read already.
    #[inline]
    pub(crate) fn in_slot(atlas: &Atlas, tri: u32, slot: &TriSlot) -> PatchOf {
        let patch = atlas.patches[slot.patch as usize];
        let partner = if slot.joined {
            patch.tris[1 - slot.slot as usize]
        } else {
            u32::MAX
        };
        PatchOf {
            tri,
            partner,
            patch,
        }
    }
}

/// [`sample_taps`] at patch coordinates `(u, v)` of the triangle `of`.
#[inline]
pub(crate) fn uv_taps(
    atlas: &Atlas,
    of: &PatchOf,
    u: f64,
    v: f64,
    scale: f64,
) -> ([(u32, f64); 4], usize) {
    let (tri, partner, patch) = (of.tri, of.partner, of.patch);
    let s = patch.size;
    let sf = s as f64;
    let x = (u * sf - 0.5).clamp(0.0, sf - 1.0);
    let y = (v * sf - 0.5).clamp(0.0, sf - 1.0);
    let (i0, j0) = (floor(x), floor(y));
    let (fx, fy) = (x - i0, y - j0);
    let (i0, j0) = (i0 as u32, j0 as u32);
    let (i1, j1) = ((i0 + 1).min(s - 1), (j0 + 1).min(s - 1));
    let cand = [
        (i0, j0, (1.0 - fx) * (1.0 - fy)),
        (i1, j0, fx * (1.0 - fy)),
        (i0, j1, (1.0 - fx) * fy),
        (i1, j1, fx * fy),
    ];
    let mut taps = [(0u32, 0.0f64); 4];
    let mut k = 0;
    let mut total = 0.0;
    for (i, j, w) in cand {
        let owner = atlas.patch_texel_triangle(&patch, i, j);
        if w > 0.0 && (owner == tri || (owner == partner && owner != u32::MAX)) {
            taps[k] = (patch.first_texel as u32 + j * s + i, w);
            k += 1;
            total += w;
        }
    }
    if total > 0.0 {
        for e in &mut taps[..k] {
            e.1 *= scale / total;
        }
        return (taps, k);
    }
    let mut best = (f64::INFINITY, 0u32);
    for j in 0..s {
        for i in 0..s {
            if atlas.patch_texel_triangle(&patch, i, j) == tri {
                let d = (i as f64 - x).powi(2) + (j as f64 - y).powi(2);
                if d < best.0 {
                    best = (d, j * s + i);
                }
            }
        }
    }
    taps[0] = (patch.first_texel as u32 + best.1, scale);
    (taps, 1)
}

/// Plain bilinear gather: the value of `image` (`width x height`, row-major, pixel centres at
/// integers, edges clamped) at each texel's projection; zero for texels behind the camera.
pub fn bilinear_gather(
    atlas: &Atlas,
    camera: &Camera,
    image: &[[f32; 3]],
    width: u32,
    height: u32,
) -> Vec<[f32; 3]> {
    let (w, h) = (width as usize, height as usize);
    if w == 0 || h == 0 || image.len() < w * h {
        return vec![[0.0; 3]; atlas.texel_count];
    }
    atlas
        .texel_positions()
        .par_iter()
        .map(|p| {
            let Some((u, v, _)) = camera.project(p) else {
                return [0.0; 3];
            };
            if !(u.is_finite() && v.is_finite()) {
                return [0.0; 3];
            }
            let x = u.clamp(0.0, (w - 1) as f64);
            let y = v.clamp(0.0, (h - 1) as f64);
            let (x0, y0) = (x.floor() as usize, y.floor() as usize);
            let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
            let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
            let px = |xx: usize, yy: usize| image[yy * w + xx];
            let (a, b, c, d) = (px(x0, y0), px(x1, y0), px(x0, y1), px(x1, y1));
            let mut o = [0.0f32; 3];
            for k in 0..3 {
                o[k] = (a[k] * (1.0 - fx) + b[k] * fx) * (1.0 - fy)
                    + (c[k] * (1.0 - fx) + d[k] * fx) * fy;
            }
            o
        })
        .collect()
}

/// Per texel: used, front-facing (face normal) and unoccluded in this view
/// ([`crate::raster::is_visible_with`] with [`VISIBILITY_EPS`], counting hits on triangles that
/// share a vertex with the texel's triangle as the texel's own surface).
pub fn visible_texels(atlas: &Atlas, camera: &Camera, raster: &Raster) -> Vec<bool> {
    (0..atlas.texel_count)
        .into_par_iter()
        .map(|t| {
            let tri = atlas.texel_triangle(t);
            if tri == u32::MAX {
                return false;
            }
            let own = atlas.triangle_vertices(tri as usize);
            is_visible_with(
                raster,
                camera,
                &atlas.texel_position(t),
                &atlas.triangle_normal(tri as usize),
                VISIBILITY_EPS,
                |hit| {
                    hit == tri
                        || atlas
                            .triangle_vertices(hit as usize)
                            .iter()
                            .any(|v| own.contains(v))
                },
            )
        })
        .collect()
}
