//! Fast multisampled rendering for interactive display (`wavetex view`): a visibility buffer,
//! and a resolve that shades a pixel once when all its covered sub-samples see one triangle.
//!
//! [`rasterize_visibility`] scans the triangles of [`crate::rasterize`] with the same edge
//! functions, coverage rule and spans, so every sub-sample is covered by the same triangles,
//! but it keeps per sub-sample only the nearest triangle and its `1 / Z`, linear in the image
//! and stepped along each row's covered samples (one addition per sub-sample, no division;
//! `rasterize` divides per sub-sample to store `Z` and the barycentrics of every triangle that
//! wins a depth test), and only for the rectangle of pixels the triangles reach.
//! [`VisibilityBuffer::texels_to_pixels`] then resolves each pixel:
//! - its coverage is that of `rasterize` (same sub-samples hit);
//! - a pixel whose covered sub-samples all see one triangle (most of them) is shaded once: the
//!   bilinear texel lookup of [`crate::texels_to_pixels`] at the centroid of those sub-samples,
//!   weighted by their count, instead of the mean of the lookups at each of them;
//! - a pixel on an edge between triangles is shaded per sub-sample, as `texels_to_pixels` does.
//!
//! The image differs from `texels_to_pixels` of `rasterize` by that centroid lookup (a bilinear
//! at the centre of four points against its mean over them: within one texel's variation) and
//! where two surfaces are within rounding of the same depth. On spot-36 at 512 x 512 with 2 x 2
//! sub-samples it is about 3x faster (docs/RESULTS.md, "Viewer frames").

use rayon::prelude::*;

use crate::atlas::bary_to_uv;
use crate::atlas::Atlas;
use crate::camera::Camera;
use crate::mesh::Mesh;
use crate::raster::{prepared, RasterParams, RowOffsets, Scanner, Setup, BAND};
use crate::sampling::{texels_of_triangles, uv_taps, PatchOf};

/// Bytes per sub-sample of a [`VisibilityBuffer`] (the setup index and `1 / Z`).
pub const VISIBILITY_BYTES_PER_SAMPLE: u64 = 8;

/// Per sub-sample of a view, the nearest triangle. Stored for the pixels the triangles'
/// bounding boxes reach alone (the others are background), in the layout of [`crate::Raster`]
/// over that rectangle: pixel by pixel, sub-samples row-major inside a pixel. See the module
/// doc.
pub struct VisibilityBuffer {
    width: u32,
    height: u32,
    n: u32,
    /// The stored rectangle of pixels: its columns and rows.
    cols: std::ops::Range<usize>,
    rows: std::ops::Range<usize>,
    /// Per sub-sample of the rectangle, the index into `setups` of the nearest triangle
    /// (`u32::MAX`: none).
    hit: Vec<u32>,
    setups: Vec<Setup>,
}

impl std::fmt::Debug for VisibilityBuffer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VisibilityBuffer")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("n", &self.n)
            .finish_non_exhaustive()
    }
}

/// A triangle's patch coordinates at sample position `(x, y)`: `u = nu(x, y) / d(x, y)`,
/// `v = nv(x, y) / d(x, y)`, each of `nu`, `nv`, `d` affine (`p[0] x + p[1] y + p[2]`):
/// perspective-correct interpolation of the vertices' patch coordinates, with `d` the sum of
/// the edge functions over the vertices' depths.
struct UvPlane {
    nu: [f64; 3],
    nv: [f64; 3],
    d: [f64; 3],
    of: PatchOf,
}

/// Rasterizes `mesh` into `camera`'s image with `params.samples_per_axis` squared sub-samples
/// per pixel (without the back faces when `params.cull_back_faces`), keeping the nearest
/// triangle per sub-sample (module doc). Its memory is
/// [`VISIBILITY_BYTES_PER_SAMPLE`] per sub-sample.
pub fn rasterize_visibility(
    mesh: &Mesh,
    camera: &Camera,
    params: &RasterParams,
) -> VisibilityBuffer {
    let (n, tris) = prepared(mesh, camera, params);
    let scanner = Scanner::new(&tris, camera.width, camera.height, n, true);
    let (width, height, spp) = (scanner.width, scanner.height, scanner.spp);
    // The rectangle the triangles reach, its first row moved up to a band's first: each band
    // of the scanner is then one chunk of the rectangle's rows.
    let (cols, reached) = reach(&scanner.setups, n, width, height);
    let first_band = reached.start / BAND as usize;
    let rows = (first_band * BAND as usize).min(reached.end)..reached.end;
    let row_pixels = cols.len();
    let total = row_pixels * rows.len() * spp;
    let mut hit = vec![u32::MAX; total];
    let mut inv_depth = vec![0.0f32; total];
    // Per sample column, its offset in a row of the rectangle's pixels (only the columns the
    // triangles reach are read).
    let c0 = cols.start as u32;
    let col_off: Vec<usize> = (0..width * n)
        .map(|sx| (sx / n).saturating_sub(c0) as usize * spp + (sx % n) as usize)
        .collect();
    let layout = Layout {
        n,
        spp,
        row_pixels,
        col_off: &col_off,
    };
    let band_len = (BAND as usize * row_pixels * spp).max(1);
    let band_rows = BAND * n;
    hit.par_chunks_mut(band_len)
        .zip(inv_depth.par_chunks_mut(band_len))
        .enumerate()
        .for_each(|(i, (hit, inv_depth))| {
            let band = first_band + i;
            let y0 = band as u32 * band_rows;
            let y1 = ((band as u32 + 1) * BAND).min(height) * n; // exclusive, sample rows
            for &k in &scanner.band_lists[band] {
                let su = &scanner.setups[k as usize];
                draw_visibility(su, k, y0, y1, &layout, hit, inv_depth);
            }
        });
    VisibilityBuffer {
        width,
        height,
        n,
        cols,
        rows,
        hit,
        setups: scanner.setups,
    }
}

/// Where a band's sub-samples lie in a [`VisibilityBuffer`].
struct Layout<'a> {
    n: u32,
    spp: usize,
    /// Pixels per row of the stored rectangle.
    row_pixels: usize,
    /// Per sample column of the image, its offset in a row of the rectangle's pixels.
    col_off: &'a [usize],
}

/// The columns and rows of pixels that the bounding boxes of `setups` (sample units, `n` per
/// pixel axis) reach in a `width x height` image; empty ranges for none.
fn reach(
    setups: &[Setup],
    n: u32,
    width: u32,
    height: u32,
) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
    let (mut px0, mut px1, mut py0, mut py1) = (u32::MAX, 0, u32::MAX, 0);
    for su in setups {
        px0 = px0.min(su.x0 / n);
        px1 = px1.max(su.x1 / n);
        py0 = py0.min(su.y0 / n);
        py1 = py1.max(su.y1 / n);
    }
    let (w, h) = (width as usize, height as usize);
    if px0 > px1 || py0 > py1 {
        return (0..0, 0..0);
    }
    (
        (px0 as usize).min(w)..(px1 as usize + 1).min(w),
        (py0 as usize).min(h)..(py1 as usize + 1).min(h),
    )
}

/// Draws setup `k` into one band (sample rows `y0..y1`).
fn draw_visibility(
    su: &Setup,
    k: u32,
    y0: u32,
    y1: u32,
    layout: &Layout<'_>,
    hit: &mut [u32],
    inv_depth: &mut [f32],
) {
    let ya = su.y0.max(y0);
    let yb = su.y1.min(y1.saturating_sub(1));
    if ya > yb || y1 == 0 {
        return;
    }
    let (n, spp, row_pixels) = (layout.n, layout.spp, layout.row_pixels);
    // `sum q_k / z_k` over `sum q_k` is `1 / Z`; `sum q_k` is twice the signed area, the same
    // for every sample, so one scale per triangle replaces the division.
    let [e0, e1, e2] = su.e;
    let area2 = {
        let (x, y) = (f64::from(su.x0), f64::from(su.y0));
        e0.eval(x, y) + e1.eval(x, y) + e2.eval(x, y)
    };
    if !(area2.is_finite() && area2 > 0.0) {
        return;
    }
    let iz = su.inv_z.map(|v| v / area2);
    // `1 / Z` is affine in the sample position: along a row it steps by the sum of the edge
    // functions' `x` coefficients over the vertices' depths. Coverage is `row_cover`'s, exact;
    // `1 / Z` is stepped from the row's first sample, within rounding of evaluating it at each
    // (which decides only between surfaces at the same depth).
    let planes = [e0.plane(), e1.plane(), e2.plane()];
    let step = planes[0][0] * iz[0] + planes[1][0] * iz[1] + planes[2][0] * iz[2];
    let mut rows = RowOffsets::new(ya - y0, n, row_pixels * spp);
    for sy in ya..=yb {
        let y = f64::from(sy);
        let row_off = rows.next_offset();
        let Some((lo, hi)) = su.row_cover(y) else {
            continue;
        };
        let x = f64::from(lo);
        let mut w = e0.eval(x, y) * iz[0] + e1.eval(x, y) * iz[1] + e2.eval(x, y) * iz[2];
        for sx in lo..=hi {
            let wf = w as f32;
            w += step;
            // Nearer is a larger 1 / Z; ties keep the earlier triangle, as `rasterize` does.
            let idx = row_off + layout.col_off[sx as usize];
            if wf > 0.0 && wf > inv_depth[idx] {
                inv_depth[idx] = wf;
                hit[idx] = k;
            }
        }
    }
}

/// A bilinear lookup whose four texels are all usable: texels `(i, j)`, `(i + 1, j)`, `(i, j +
/// 1)`, `(i + 1, j + 1)` and the fractions along `i` and `j`.
struct Inner {
    t: [usize; 4],
    fx: f64,
    fy: f64,
}

/// The bilinear lookup of `uv_taps` at patch coordinates `(u, v)` of triangle `of` where its
/// four texels all belong to the triangle or its joined partner and both weights of each axis
/// are positive; `None` otherwise (the caller takes `uv_taps`, which renormalises over the
/// texels it may use). Without the renormalisation the weights differ from `uv_taps`'s by
/// rounding alone.
#[inline(always)]
fn inner_taps(of: &PatchOf, u: f64, v: f64) -> Option<Inner> {
    let s = of.patch.size;
    let sf = f64::from(s);
    let x = u * sf - 0.5;
    let y = v * sf - 0.5;
    // Inside `[0, s - 1)` on both axes (NaN fails): the floor is the truncation.
    if !(x > 0.0 && y > 0.0 && x < sf - 1.0 && y < sf - 1.0) {
        return None;
    }
    let (i0, j0) = (x as u32, y as u32);
    let (fx, fy) = (x - f64::from(i0), y - f64::from(j0));
    if !(fx > 0.0 && fy > 0.0) {
        return None;
    }
    // Texel `(i, j)` belongs to triangle A when `i + j < s` ([`crate::atlas::texel_in_a`]).
    let owner = |i: u32, j: u32| of.patch.tris[usize::from(i + j >= s)];
    let ours = |t: u32| t == of.tri || (t == of.partner && t != u32::MAX);
    if !(ours(owner(i0, j0))
        && ours(owner(i0 + 1, j0))
        && ours(owner(i0, j0 + 1))
        && ours(owner(i0 + 1, j0 + 1)))
    {
        return None;
    }
    let base = of.patch.first_texel + (j0 * s + i0) as usize;
    let s = s as usize;
    Some(Inner {
        t: [base, base + 1, base + s, base + s + 1],
        fx,
        fy,
    })
}

impl VisibilityBuffer {
    /// Image width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Image height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Sub-samples per pixel axis.
    pub fn samples_per_axis(&self) -> u32 {
        self.n
    }

    /// Per sub-sample, the mesh triangle it sees (`u32::MAX`: background), as
    /// [`crate::Raster::triangles`].
    pub fn triangles(&self) -> Vec<u32> {
        let spp = (self.n * self.n) as usize;
        let w = self.width as usize;
        let mut out = vec![u32::MAX; w * self.height as usize * spp];
        let stored = self.cols.len() * spp;
        if stored == 0 {
            return out;
        }
        for (r, src) in self.rows.clone().zip(self.hit.chunks(stored)) {
            let dst = &mut out[(r * w + self.cols.start) * spp..][..stored];
            for (d, &k) in dst.iter_mut().zip(src) {
                if k != u32::MAX {
                    *d = self.setups[k as usize].id;
                }
            }
        }
        out
    }

    /// Per texel of `atlas`: whether it belongs to a patch that a sub-sample sees, as
    /// [`crate::rendered_texels`] of a [`crate::Raster`].
    pub fn rendered_texels(&self, atlas: &Atlas) -> Vec<bool> {
        let mut seen = vec![false; self.setups.len()];
        for &k in &self.hit {
            if let Some(f) = seen.get_mut(k as usize) {
                *f = true;
            }
        }
        let mut tri_seen = vec![false; atlas.triangle_count()];
        for (su, _) in self.setups.iter().zip(&seen).filter(|(_, &s)| s) {
            if let Some(f) = tri_seen.get_mut(su.id as usize) {
                *f = true;
            }
        }
        texels_of_triangles(atlas, &tri_seen)
    }

    /// Per setup, its patch coordinates as projective functions of the sample position.
    fn uv_planes(&self, atlas: &Atlas) -> Vec<Option<UvPlane>> {
        let n_tris = atlas.triangle_count();
        self.setups
            .iter()
            .map(|su| {
                if su.id as usize >= n_tris {
                    return None;
                }
                let slot = *atlas.triangle_slot(su.id as usize);
                let mut pl = UvPlane {
                    nu: [0.0; 3],
                    nv: [0.0; 3],
                    d: [0.0; 3],
                    of: PatchOf::new(atlas, su.id),
                };
                for (j, e) in su.e.iter().enumerate() {
                    let q = e.plane();
                    let (u, v) = bary_to_uv(&slot, su.attr[j]);
                    let iz = su.inv_z[j];
                    for (c, qc) in q.iter().enumerate() {
                        pl.d[c] += iz * qc;
                        pl.nu[c] += iz * u * qc;
                        pl.nv[c] += iz * v * qc;
                    }
                }
                Some(pl)
            })
            .collect()
    }

    /// The texel values (one per texel of `atlas`, the atlas of the rasterized mesh) resolved
    /// into pixels (module doc): premultiplied colours and coverage, row-major, as
    /// [`crate::texels_to_pixels`] returns them.
    pub fn texels_to_pixels(
        &self,
        atlas: &Atlas,
        texels: &[[f32; 3]],
    ) -> (Vec<[f32; 3]>, Vec<f32>) {
        let (w, h, n) = (self.width as usize, self.height as usize, self.n);
        let spp = (n * n) as usize;
        let inv = 1.0 / spp as f64;
        let mut rgb = vec![[0.0f32; 3]; w * h];
        let mut cov = vec![0.0f32; w * h];
        if w == 0 {
            return (rgb, cov);
        }
        let planes = self.uv_planes(atlas);
        let usable = |k: u32| planes.get(k as usize).is_some_and(|p| p.is_some());
        let (cols, rows) = (self.cols.clone(), self.rows.clone());
        let row_samples = cols.len() * spp;
        rgb.par_chunks_mut(w)
            .zip(cov.par_chunks_mut(w))
            .enumerate()
            .filter(|(y, _)| rows.contains(y))
            .for_each(|(y, (rgb_row, cov_row))| {
                let add = |px: &mut [f64; 3], k: u32, sx: f64, sy: f64, weight: f64| {
                    let Some(Some(pl)) = planes.get(k as usize) else {
                        return false;
                    };
                    let at = |p: &[f64; 3]| p[0] * sx + p[1] * sy + p[2];
                    let d = at(&pl.d);
                    if !(d > 0.0 && d.is_finite()) {
                        return false;
                    }
                    let r = 1.0 / d;
                    let (u, v) = (at(&pl.nu) * r, at(&pl.nv) * r);
                    if let Some(Inner { t, fx, fy }) = inner_taps(&pl.of, u, v) {
                        // The 2 x 2 texels all the triangle's (or its partner's): the bilinear
                        // weights need no renormalisation (most lookups).
                        let at = |t: usize| texels.get(t).copied().unwrap_or([0.0; 3]);
                        let (a, b, c, e) = (at(t[0]), at(t[1]), at(t[2]), at(t[3]));
                        let (gx, gy) = (1.0 - fx, 1.0 - fy);
                        for ch in 0..3 {
                            let top = gx * f64::from(a[ch]) + fx * f64::from(b[ch]);
                            let bottom = gx * f64::from(c[ch]) + fx * f64::from(e[ch]);
                            px[ch] += weight * (gy * top + fy * bottom);
                        }
                        return true;
                    }
                    let (taps, m) = uv_taps(atlas, &pl.of, u, v, weight);
                    for &(t, wt) in &taps[..m] {
                        if let Some(v) = texels.get(t as usize) {
                            for c in 0..3 {
                                px[c] += wt * f64::from(v[c]);
                            }
                        }
                    }
                    true
                };
                // Per pixel, its covered sub-samples grouped by triangle: (setup, count, sum of
                // sub-sample columns, sum of rows).
                let mut groups: Vec<(u32, u32, u32, u32)> = Vec::with_capacity(spp);
                // The sums of the sub-sample columns (and rows) of a whole pixel.
                let whole = n * n * (n - 1) / 2;
                for x in cols.clone() {
                    let first = (y - rows.start) * row_samples + (x - cols.start) * spp;
                    let samples = &self.hit[first..first + spp];
                    groups.clear();
                    let mut hits = 0u32;
                    let k0 = samples[0];
                    if samples.iter().all(|&k| k == k0) {
                        // One triangle (or none) over the whole pixel: most pixels.
                        if !usable(k0) {
                            continue;
                        }
                        hits = spp as u32;
                        groups.push((k0, hits, whole, whole));
                    } else {
                        for (s, &k) in samples.iter().enumerate() {
                            if !usable(k) {
                                continue;
                            }
                            hits += 1;
                            let (i, j) = (s as u32 % n, s as u32 / n);
                            match groups.iter_mut().find(|g| g.0 == k) {
                                Some(g) => {
                                    g.1 += 1;
                                    g.2 += i;
                                    g.3 += j;
                                }
                                None => groups.push((k, 1, i, j)),
                            }
                        }
                    }
                    let (bx, by) = (f64::from(x as u32 * n), f64::from(y as u32 * n));
                    let mut px = [0.0f64; 3];
                    for &(k, c, si, sj) in &groups {
                        let cf = f64::from(c);
                        let (mx, my) = (f64::from(si) / cf, f64::from(sj) / cf);
                        if !add(&mut px, k, bx + mx, by + my, cf * inv) {
                            // No patch coordinates at the centroid (`d` not positive: a
                            // degenerate triangle): per sub-sample.
                            for (s, _) in samples.iter().enumerate().filter(|(_, &h)| h == k) {
                                let (i, j) = (s as u32 % n, s as u32 / n);
                                add(&mut px, k, bx + f64::from(i), by + f64::from(j), inv);
                            }
                        }
                    }
                    rgb_row[x] = px.map(|v| v as f32);
                    cov_row[x] = hits as f32 / spp as f32;
                }
            });
        (rgb, cov)
    }
}
