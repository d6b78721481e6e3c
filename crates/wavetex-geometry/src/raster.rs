//! Deterministic z-buffer rasterizer.
//!
//! [`rasterize`] draws a [`Mesh`] into a [`Raster`] that stores, for every sub-sample of every
//! pixel, the triangle id (`u32::MAX` = background), the perspective-correct barycentrics of the
//! hit point with respect to that triangle's vertices 0, 1, 2, the camera depth `Z` and whether the
//! hit is front-facing. Pixel `(x, y)` covers `[x - 0.5, x + 0.5) x [y - 0.5, y + 0.5)`; with `n`
//! samples per axis, sub-sample `(i, j)` sits at `(x - 0.5 + (i + 0.5) / n, y - 0.5 + (j + 0.5) / n)`.
//! Samples are stored pixel by pixel (row-major pixels, row-major sub-samples inside a pixel).
//!
//! Coverage rule: a sample exactly on an edge belongs to the triangle that contains the sample
//! nudged by an infinitesimal `(-1, -ε)` (simulation of simplicity), and edge functions are
//! evaluated from canonically ordered endpoints, so two triangles sharing an edge compute exactly
//! negated values: every sample inside a closed mesh's silhouette is hit by exactly one triangle
//! of each surface layer, never zero or two. Triangles are clipped at the near plane. Both sides
//! are drawn; ties in depth go to the lower triangle index. Rows are processed in bands in
//! parallel; every sample's result depends only on the triangle order, so output is bit-identical
//! for any thread count.

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use crate::camera::Camera;
use crate::fastmath::{ceil, floor};
use crate::mesh::Mesh;

/// Parameters of [`rasterize`].
#[derive(Debug, Clone, PartialEq)]
pub struct RasterParams {
    /// Sub-samples per pixel axis: 1 = pixel centre only, 4 = 4 x 4 stratified sub-samples.
    pub samples_per_axis: u32,
    /// Near clipping plane (camera depth).
    pub near: f64,
    /// Skip the triangles that face away from the camera. For a closed, outward-oriented mesh
    /// ([`Mesh::is_closed_outward`]) seen from outside, the nearest surface along every ray
    /// faces the camera, so the samples are the same except where two surfaces meet within
    /// rounding of the same depth; about half the triangles are drawn. Default off (both sides
    /// drawn).
    pub cull_back_faces: bool,
}

impl Default for RasterParams {
    fn default() -> Self {
        RasterParams {
            samples_per_axis: 1,
            near: 1e-4,
            cull_back_faces: false,
        }
    }
}

/// The triangles of `mesh` clipped and projected for `camera`, without the back faces when
/// `params.cull_back_faces`; and the sub-samples per axis.
pub(crate) fn prepared(
    mesh: &Mesh,
    camera: &Camera,
    params: &RasterParams,
) -> (u32, Vec<ScreenTri>) {
    let n = params.samples_per_axis.max(1);
    let mut tris = prepare_perspective(mesh, camera, n, params.near.max(1e-12));
    if params.cull_back_faces {
        tris.retain(|t| t.front);
    }
    (n, tris)
}

/// One sub-sample of a [`Raster`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Triangle id, `u32::MAX` for background.
    pub tri: u32,
    /// Perspective-correct barycentrics with respect to the triangle's vertices 0, 1, 2.
    pub bary: [f32; 3],
    /// Camera depth `Z` (`f32::INFINITY` for background).
    pub depth: f32,
    /// Whether the hit triangle faces the camera.
    pub front: bool,
}

impl Sample {
    /// Whether the sample hit the mesh.
    pub fn is_hit(&self) -> bool {
        self.tri != u32::MAX
    }
}

/// Result of rasterizing a mesh into one view.
#[derive(Debug, Clone, PartialEq)]
pub struct Raster {
    width: u32,
    height: u32,
    n: u32,
    tri: Vec<u32>,
    bary: Vec<[f32; 3]>,
    depth: Vec<f32>,
    front: Vec<bool>,
    /// Per mesh triangle, plane `(n, d)` in camera coordinates with `n . X + d = 0`.
    planes: Vec<[f64; 4]>,
}

impl Raster {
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
    /// Sub-samples per pixel.
    pub fn samples_per_pixel(&self) -> usize {
        (self.n * self.n) as usize
    }
    /// Index of sub-sample `(i, j)` of pixel `(x, y)` in the flat sample arrays.
    pub fn sample_index(&self, x: u32, y: u32, i: u32, j: u32) -> usize {
        (y as usize * self.width as usize + x as usize) * self.samples_per_pixel()
            + (j * self.n + i) as usize
    }
    /// Pixel coordinates of sub-sample `(i, j)` of pixel `(x, y)`.
    pub fn sample_position(&self, x: u32, y: u32, i: u32, j: u32) -> (f64, f64) {
        let n = self.n as f64;
        (
            x as f64 - 0.5 + (i as f64 + 0.5) / n,
            y as f64 - 0.5 + (j as f64 + 0.5) / n,
        )
    }
    /// Sample at flat index `s`.
    pub fn sample(&self, s: usize) -> Sample {
        Sample {
            tri: self.tri[s],
            bary: self.bary[s],
            depth: self.depth[s],
            front: self.front[s],
        }
    }
    /// All sub-samples of pixel `(x, y)` (background ones included), row-major.
    pub fn samples(&self, x: u32, y: u32) -> impl Iterator<Item = Sample> + '_ {
        let start = self.sample_index(x, y, 0, 0);
        (start..start + self.samples_per_pixel()).map(move |s| self.sample(s))
    }
    /// Fraction of the pixel's sub-samples that hit the mesh.
    pub fn coverage(&self, x: u32, y: u32) -> f32 {
        let start = self.sample_index(x, y, 0, 0);
        let m = self.samples_per_pixel();
        let hits = self.tri[start..start + m]
            .iter()
            .filter(|&&t| t != u32::MAX)
            .count();
        hits as f32 / m as f32
    }
    /// Whether the pixel centre hits the mesh. For odd `n` this is the middle sub-sample (with
    /// `n = 1` the sample is the pixel centre); for even `n`, whether more than half the
    /// sub-samples hit.
    pub fn hit_center(&self, x: u32, y: u32) -> bool {
        if self.n % 2 == 1 {
            let h = self.n / 2;
            self.tri[self.sample_index(x, y, h, h)] != u32::MAX
        } else {
            self.coverage(x, y) > 0.5
        }
    }
    /// Depth at the pixel centre (middle sub-sample for odd `n`, nearest of the hits otherwise),
    /// `None` when nothing was hit.
    pub fn depth_at_center(&self, x: u32, y: u32) -> Option<f32> {
        if self.n % 2 == 1 {
            let h = self.n / 2;
            let d = self.depth[self.sample_index(x, y, h, h)];
            d.is_finite().then_some(d)
        } else {
            self.samples(x, y)
                .filter(|s| s.is_hit())
                .map(|s| s.depth)
                .reduce(f32::min)
        }
    }
    /// Triangle id per sample (flat, pixel-major).
    pub fn triangles(&self) -> &[u32] {
        &self.tri
    }
    /// Barycentrics per sample.
    pub fn barycentrics(&self) -> &[[f32; 3]] {
        &self.bary
    }
    /// Camera depth per sample.
    pub fn depths(&self) -> &[f32] {
        &self.depth
    }
    /// Front-facing flag per sample.
    pub fn front_facing(&self) -> &[bool] {
        &self.front
    }
    /// Camera depth `Z` at which the ray through `(u, v)` meets the plane of triangle `t`
    /// (`None` when the ray is parallel to it or `t` is out of range).
    pub fn plane_depth(&self, camera: &Camera, t: u32, u: f64, v: f64) -> Option<f64> {
        let p = self.planes.get(t as usize)?;
        let d = camera.ray_direction_camera(u, v);
        let den = p[0] * d.x + p[1] * d.y + p[2] * d.z;
        if den.abs() < 1e-300 {
            return None;
        }
        let z = -p[3] / den;
        (z.is_finite() && z > 0.0).then_some(z)
    }
    /// Nearest sub-sample index to pixel coordinates `(u, v)`, `None` outside the image.
    pub fn nearest_sample(&self, u: f64, v: f64) -> Option<usize> {
        let n = self.n as f64;
        let sx = ((u + 0.5) * n).floor();
        let sy = ((v + 0.5) * n).floor();
        let (wn, hn) = ((self.width * self.n) as f64, (self.height * self.n) as f64);
        if !(sx >= 0.0 && sy >= 0.0 && sx < wn && sy < hn) {
            return None;
        }
        let (sx, sy) = (sx as u32, sy as u32);
        Some(self.sample_index(sx / self.n, sy / self.n, sx % self.n, sy % self.n))
    }
}

/// Whether world point `point` with surface normal `normal` is seen by `camera`: it projects into
/// the image, faces the camera, and is not occluded. The occlusion test takes the triangle hit by
/// the nearest sub-sample, intersects the ray through the point's exact projection with that
/// triangle's plane and accepts `Z_point <= Z_plane + tol`, where `tol = eps * Z_point` plus the
/// depth change of the point's own surface over one sub-sample (`footprint * (0.5 + 0.75 tan θ)`,
/// `θ` the viewing angle, `tan θ` capped at 8); a background sample counts as unoccluded
/// (silhouette).
pub fn is_visible(
    raster: &Raster,
    camera: &Camera,
    point: &Point3<f64>,
    normal: &Vector3<f64>,
    eps: f64,
) -> bool {
    is_visible_with(raster, camera, point, normal, eps, |_| false)
}

/// [`is_visible`] that also accepts the point when the nearest sub-sample hit a triangle for
/// which `same_surface(tri)` is true (e.g. the point's own triangle or its one-ring).
pub fn is_visible_with(
    raster: &Raster,
    camera: &Camera,
    point: &Point3<f64>,
    normal: &Vector3<f64>,
    eps: f64,
    same_surface: impl Fn(u32) -> bool,
) -> bool {
    let to_cam = camera.center() - point;
    let cos = normal.dot(&to_cam);
    if cos.is_nan() || cos <= 0.0 {
        return false;
    }
    let Some((u, v, z)) = camera.project(point) else {
        return false;
    };
    if !camera.contains(u, v) {
        return false;
    }
    let Some(s) = raster.nearest_sample(u, v) else {
        return false;
    };
    let t = raster.tri[s];
    if t == u32::MAX || same_surface(t) {
        return true;
    }
    let z_occ = raster
        .plane_depth(camera, t, u, v)
        .unwrap_or(raster.depth[s] as f64);
    let c = (cos / (normal.norm() * to_cam.norm())).clamp(1e-9, 1.0);
    let tan = ((1.0 - c * c).sqrt() / c).min(8.0);
    let footprint = z / (camera.fx.min(camera.fy) * raster.n as f64);
    z <= z_occ + eps * z + footprint * (0.5 + 0.75 * tan)
}

/// A triangle ready for scan conversion, in sample coordinates (sample centres at integers).
#[derive(Debug, Clone, Copy)]
pub(crate) struct ScreenTri {
    pub p: [[f64; 2]; 3],
    /// Depth per vertex (camera `Z`, or orthographic depth).
    pub z: [f64; 3],
    /// Barycentrics of the original mesh triangle at each vertex.
    pub attr: [[f64; 3]; 3],
    pub id: u32,
    pub front: bool,
}

pub(crate) struct Buffers {
    pub tri: Vec<u32>,
    pub bary: Vec<[f32; 3]>,
    pub depth: Vec<f32>,
    pub front: Vec<bool>,
}

const BARY_ID: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// Clips and projects all triangles for a perspective camera.
pub(crate) fn prepare_perspective(
    mesh: &Mesh,
    camera: &Camera,
    n: u32,
    near: f64,
) -> Vec<ScreenTri> {
    let nf = n as f64;
    let cam: Vec<Point3<f64>> = mesh.positions.iter().map(|p| camera.to_camera(p)).collect();
    let to_screen = |c: &Point3<f64>| -> [f64; 2] {
        let u = camera.fx * c.x / c.z + camera.cx;
        let v = camera.fy * c.y / c.z + camera.cy;
        [(u + 0.5) * nf - 0.5, (v + 0.5) * nf - 0.5]
    };
    let screen: Vec<[f64; 2]> = cam
        .iter()
        .map(|c| {
            if c.z >= near {
                to_screen(c)
            } else {
                [f64::NAN; 2]
            }
        })
        .collect();
    let mut out = Vec::with_capacity(mesh.triangles.len());
    for (t, tri) in mesh.triangles.iter().enumerate() {
        let idx = tri.map(|v| v as usize);
        let c = idx.map(|i| cam[i]);
        let nrm = (c[1] - c[0]).cross(&(c[2] - c[0]));
        let front = nrm.dot(&c[0].coords) < 0.0;
        let inside = c.map(|p| p.z >= near);
        if inside.iter().all(|&b| b) {
            out.push(ScreenTri {
                p: idx.map(|i| screen[i]),
                z: c.map(|p| p.z),
                attr: BARY_ID,
                id: t as u32,
                front,
            });
            continue;
        }
        if !inside.iter().any(|&b| b) {
            continue;
        }
        // Sutherland-Hodgman against z = near; edge interpolation from the lower mesh index.
        let mut poly: Vec<(Point3<f64>, [f64; 3])> = Vec::with_capacity(4);
        for k in 0..3 {
            let k2 = (k + 1) % 3;
            if inside[k] {
                poly.push((c[k], BARY_ID[k]));
            }
            if inside[k] != inside[k2] {
                let (a, b) = if idx[k] < idx[k2] { (k, k2) } else { (k2, k) };
                let s = (near - c[a].z) / (c[b].z - c[a].z);
                let p = c[a] + (c[b] - c[a]) * s;
                let mut at = [0.0; 3];
                at[a] = 1.0 - s;
                at[b] = s;
                poly.push((Point3::new(p.x, p.y, near), at));
            }
        }
        for k in 1..poly.len().saturating_sub(1) {
            let vs = [poly[0], poly[k], poly[k + 1]];
            out.push(ScreenTri {
                p: vs.map(|(p, _)| to_screen(&p)),
                z: vs.map(|(p, _)| p.z),
                attr: vs.map(|(_, a)| a),
                id: t as u32,
                front,
            });
        }
    }
    out
}

/// Scan-converts `tris` into buffers of `width x height` pixels with `n x n` samples each.
pub(crate) fn scan(
    tris: &[ScreenTri],
    width: u32,
    height: u32,
    n: u32,
    perspective: bool,
) -> Buffers {
    scan_impl(tris, width, height, n, perspective, None, false)
}

/// [`scan`] keeping the depth buffer alone (shadow maps): the same samples, the same depth
/// arithmetic and test, so the depths are bit-identical to [`scan`]'s; the triangle,
/// barycentric and facing buffers are neither filled nor allocated.
pub(crate) fn scan_depth(
    tris: &[ScreenTri],
    width: u32,
    height: u32,
    n: u32,
    perspective: bool,
) -> Vec<f32> {
    scan_impl(tris, width, height, n, perspective, None, true).depth
}

/// Samples of a one-sample-per-pixel image, chosen: a bit per sample, and per 64-bit word of a
/// row the number of chosen samples before it (row-major), so that a chosen sample's index in
/// the image's chosen samples is that count plus the bits below it in its word.
pub(crate) struct ChosenSamples {
    words_per_row: usize,
    bits: Vec<u64>,
    before: Vec<u32>,
    count: usize,
}

impl ChosenSamples {
    /// The distinct samples among `(column, row)` pairs (each inside a `width x height` image),
    /// and per pair its index among them.
    pub(crate) fn new(
        width: u32,
        height: u32,
        pairs: &[(u32, u32)],
    ) -> (ChosenSamples, Vec<usize>) {
        let words_per_row = (width as usize).div_ceil(64);
        let words = words_per_row * height as usize;
        let mut bits = vec![0u64; words];
        for &(x, y) in pairs {
            bits[y as usize * words_per_row + x as usize / 64] |= 1 << (x % 64);
        }
        let mut before = vec![0u32; words];
        let mut count = 0usize;
        for (b, w) in before.iter_mut().zip(&bits) {
            *b = count as u32;
            count += w.count_ones() as usize;
        }
        let chosen = ChosenSamples {
            words_per_row,
            bits,
            before,
            count,
        };
        let index = pairs
            .iter()
            .map(|&(x, y)| {
                chosen.index(y as usize * chosen.words_per_row + x as usize / 64, x % 64)
            })
            .collect();
        (chosen, index)
    }

    /// Index of the chosen sample at bit `bit` of word `word`.
    #[inline]
    fn index(&self, word: usize, bit: u32) -> usize {
        let below = self.bits[word] & ((1u64 << bit) - 1);
        self.before[word] as usize + below.count_ones() as usize
    }
}

/// The depths [`scan_depth`] (one sample per pixel) would give at `chosen` samples alone, in
/// their order: the same triangles, coverage rule and arithmetic ([`Setup::depth_weights`]; a
/// depth buffer keeps its minimum whatever the triangles' order), without drawing the samples
/// nobody reads. Shadow tests read a few percent of a map's samples (docs/RESULTS.md, "Viewer
/// frames: shadow tests at the texels alone").
pub(crate) fn scan_depth_at(
    tris: &[ScreenTri],
    width: u32,
    height: u32,
    perspective: bool,
    chosen: &ChosenSamples,
) -> Vec<f32> {
    let (wn, hn) = (f64::from(width), f64::from(height));
    let mut depth = vec![f32::INFINITY; chosen.count];
    let wpr = chosen.words_per_row;
    for st in tris {
        let Some(su) = Setup::new(st, wn, hn, perspective) else {
            continue;
        };
        let [e0, e1, e2] = su.e;
        let (w0, w1) = ((su.x0 / 64) as usize, (su.x1 / 64) as usize);
        for sy in su.y0..=su.y1 {
            let y = f64::from(sy);
            let row = sy as usize * wpr;
            // The chosen samples within the bounding box, each tested (a row of a small
            // triangle holds about one: cheaper than finding the row's span).
            for word in w0..=w1 {
                let lo = if word == w0 { su.x0 % 64 } else { 0 };
                let hi = if word == w1 { su.x1 % 64 } else { 63 };
                let mask = (u64::MAX << lo) & (u64::MAX >> (63 - hi));
                let mut m = chosen.bits[row + word] & mask;
                while m != 0 {
                    let bit = m.trailing_zeros();
                    m &= m - 1;
                    let x = f64::from(word as u32 * 64 + bit);
                    let q = [e0.eval(x, y), e1.eval(x, y), e2.eval(x, y)];
                    if !(e0.inside(q[0]) & e1.inside(q[1]) & e2.inside(q[2])) {
                        continue;
                    }
                    if let Some((d, _)) = su.depth_weights(q) {
                        let slot = &mut depth[chosen.index(row + word, bit)];
                        let d32 = d as f32;
                        if d32 < *slot {
                            *slot = d32;
                        }
                    }
                }
            }
        }
    }
    depth
}

fn scan_impl(
    tris: &[ScreenTri],
    width: u32,
    height: u32,
    n: u32,
    perspective: bool,
    counts: Option<&mut [u32]>,
    depth_only: bool,
) -> Buffers {
    let scanner = Scanner::new(tris, width, height, n, perspective);
    let bands = scanner.bands();
    scanner.scan_bands(0..bands, counts, depth_only)
}

/// Rows of a scan band: bands are drawn independently, so any range of them can be scanned
/// alone with the same samples.
pub(crate) const BAND: u32 = 16;

/// Triangles set up for scanning, binned by band (in triangle order).
pub(crate) struct Scanner {
    pub(crate) width: u32,
    pub(crate) height: u32,
    pub(crate) n: u32,
    pub(crate) spp: usize,
    /// Per sample column of the image, its offset in a row of pixels' samples.
    pub(crate) col_off: Vec<usize>,
    pub(crate) setups: Vec<Setup>,
    /// Per band of [`BAND`] rows, the setups that reach it, in triangle order.
    pub(crate) band_lists: Vec<Vec<u32>>,
}

impl Scanner {
    pub(crate) fn new(
        tris: &[ScreenTri],
        width: u32,
        height: u32,
        n: u32,
        perspective: bool,
    ) -> Scanner {
        let spp = (n * n) as usize;
        let bands = if width == 0 {
            0
        } else {
            height.div_ceil(BAND) as usize
        };
        let col_off: Vec<usize> = (0..width * n)
            .map(|sx| (sx / n) as usize * spp + (sx % n) as usize)
            .collect();
        // One setup per triangle (in triangle order), binned by band rows.
        let (wn, hn) = ((width * n) as f64, (height * n) as f64);
        let setups: Vec<Setup> = tris
            .iter()
            .filter_map(|st| Setup::new(st, wn, hn, perspective))
            .collect();
        let band_rows = BAND * n;
        let mut band_lists: Vec<Vec<u32>> = vec![Vec::new(); bands];
        for (k, su) in setups.iter().enumerate() {
            for list in band_lists
                .iter_mut()
                .take((su.y1 / band_rows) as usize + 1)
                .skip((su.y0 / band_rows) as usize)
            {
                list.push(k as u32);
            }
        }
        Scanner {
            width,
            height,
            n,
            spp,
            col_off,
            setups,
            band_lists,
        }
    }

    fn bands(&self) -> usize {
        self.band_lists.len()
    }

    /// Scans the bands `bands` (rows `16 * start ..` up to `16 * end` or the image's last)
    /// into buffers of those rows alone.
    fn scan_bands(
        &self,
        bands: std::ops::Range<usize>,
        counts: Option<&mut [u32]>,
        depth_only: bool,
    ) -> Buffers {
        let (width, height, n, spp) = (self.width, self.height, self.n, self.spp);
        let row0 = (bands.start as u32 * BAND).min(height);
        let row1 = (bands.end as u32 * BAND).min(height);
        let total = width as usize * (row1 - row0) as usize * spp;
        let full = if depth_only { 0 } else { total };
        let mut buf = Buffers {
            tri: vec![u32::MAX; full],
            bary: vec![[0.0; 3]; full],
            depth: vec![f32::INFINITY; total],
            front: vec![false; full],
        };
        let band_len = BAND as usize * width as usize * spp;
        let band_rows = BAND * n;
        let col_off = &self.col_off;
        let setups = &self.setups;
        let band_lists = &self.band_lists[bands.clone()];
        let first = bands.start;
        let mut dummy: Vec<u32> = Vec::new();
        let counting = counts.is_some();
        let counts: &mut [u32] = match counts {
            Some(c) => c,
            None => &mut dummy,
        };
        if depth_only {
            buf.depth
                .par_chunks_mut(band_len)
                .enumerate()
                .for_each(|(i, depth)| {
                    let band = first + i;
                    let mut out = BandOut {
                        tri: &mut [],
                        bary: &mut [],
                        depth,
                        front: &mut [],
                        counts: None,
                        y0: band as u32 * band_rows,
                        y1: ((band as u32 + 1) * BAND).min(height) * n,
                        n,
                        spp,
                        row_pixels: width as usize,
                        col_off,
                    };
                    for &k in &band_lists[i] {
                        out.draw::<false>(&setups[k as usize]);
                    }
                });
            return buf;
        }
        let count_chunks: Vec<Option<&mut [u32]>> = if counting {
            counts.chunks_mut(band_len).map(Some).collect()
        } else {
            (0..band_lists.len()).map(|_| None).collect()
        };
        buf.tri
            .par_chunks_mut(band_len)
            .zip(buf.bary.par_chunks_mut(band_len))
            .zip(buf.depth.par_chunks_mut(band_len))
            .zip(buf.front.par_chunks_mut(band_len))
            .zip(count_chunks.into_par_iter())
            .enumerate()
            .for_each(|(i, ((((tri, bary), depth), front), counts))| {
                let band = first + i;
                let y0 = band as u32 * band_rows;
                let y1 = ((band as u32 + 1) * BAND).min(height) * n; // exclusive, sample rows
                let mut out = BandOut {
                    tri,
                    bary,
                    depth,
                    front,
                    counts,
                    y0,
                    y1,
                    n,
                    spp,
                    row_pixels: width as usize,
                    col_off,
                };
                for &k in &band_lists[i] {
                    out.draw::<true>(&setups[k as usize]);
                }
            });
        buf
    }
}

struct BandOut<'a> {
    tri: &'a mut [u32],
    bary: &'a mut [[f32; 3]],
    depth: &'a mut [f32],
    front: &'a mut [bool],
    counts: Option<&'a mut [u32]>,
    y0: u32,
    y1: u32,
    n: u32,
    spp: usize,
    row_pixels: usize,
    col_off: &'a [usize],
}

/// Per-triangle scan-conversion setup (computed once, shared by all bands).
pub(crate) struct Setup {
    pub(crate) e: [Edge; 3],
    pub(crate) x0: u32,
    pub(crate) x1: u32,
    pub(crate) y0: u32,
    pub(crate) y1: u32,
    /// Per vertex: `1 / z` (perspective) or 1 (orthographic).
    pub(crate) inv_z: [f64; 3],
    z: [f64; 3],
    pub(crate) attr: [[f64; 3]; 3],
    pub(crate) id: u32,
    pub(crate) front: bool,
    perspective: bool,
}

impl Setup {
    /// Depth and perspective-correct weights (`lambda_k / z_k`, normalised) of a covered
    /// sample whose edge functions are `q`; `None` where the weights do not sum to a positive
    /// number. The one arithmetic of every scan, dense or at chosen samples.
    #[inline(always)]
    pub(crate) fn depth_weights(&self, q: [f64; 3]) -> Option<(f64, [f64; 3])> {
        let w = [
            q[0] * self.inv_z[0],
            q[1] * self.inv_z[1],
            q[2] * self.inv_z[2],
        ];
        let ws = w[0] + w[1] + w[2];
        if ws.is_nan() || ws <= 0.0 {
            return None;
        }
        let r = 1.0 / ws;
        let w = [w[0] * r, w[1] * r, w[2] * r];
        let depth = if self.perspective {
            (q[0] + q[1] + q[2]) * r
        } else {
            w[0] * self.z[0] + w[1] * self.z[1] + w[2] * self.z[2]
        };
        Some((depth, w))
    }

    /// Exactly the sample columns of sample row `y` that the triangle covers (the samples whose
    /// three edge functions are [`Edge::inside`]), as an inclusive range; `None` when none is.
    ///
    /// Within a row each edge function is monotone in `x`: `sign * (dx (y - ay) - dy (x - ax))`
    /// rounds `x - ax`, the product by `dy` and the difference monotonically, so an edge's
    /// inside samples are a prefix or a suffix of the row (all or none of it for a horizontal
    /// edge) and the three edges' together an interval. Each end is found by testing that
    /// edge alone inward from a bound one sample outside its crossing of the row (`ax + (y -
    /// ay) dx / dy`, with `dx / dy` computed once per edge: it can differ from the per-row
    /// quotient in the last bits, far inside that margin), so the samples between need no test:
    /// the same samples as testing every one of the span, and the same depths and weights, with
    /// fewer tests and no unpredictable branch per sample (docs/RESULTS.md, "Viewer frames:
    /// shadow tests at the texels alone").
    #[inline(always)]
    pub(crate) fn row_cover(&self, y: f64) -> Option<(u32, u32)> {
        let (mut lo, mut hi) = (f64::from(self.x0), f64::from(self.x1));
        for e in &self.e {
            let b = e.sign * e.dy;
            if b == 0.0 {
                // `dy (x - ax)` is zero along the row: one test decides it all.
                if !e.inside(e.eval(lo, y)) {
                    return None;
                }
                continue;
            }
            let xb = e.ax + (y - e.ay) * e.slope;
            if b > 0.0 {
                // Decreasing in `x`: inside up to a last sample.
                let mut k = hi.min(floor(xb) + 1.0);
                while k >= lo && !e.inside(e.eval(k, y)) {
                    k -= 1.0;
                }
                hi = k;
            } else {
                let mut k = lo.max(ceil(xb) - 1.0);
                while k <= hi && !e.inside(e.eval(k, y)) {
                    k += 1.0;
                }
                lo = k;
            }
            if lo > hi {
                return None;
            }
        }
        Some((lo as u32, hi as u32))
    }

    fn new(st: &ScreenTri, wn: f64, hn: f64, perspective: bool) -> Option<Setup> {
        let [p0, p1, p2] = st.p;
        let area = (p1[0] - p0[0]) * (p2[1] - p0[1]) - (p1[1] - p0[1]) * (p2[0] - p0[0]);
        if !(area.is_finite() && area != 0.0) {
            return None;
        }
        let minx = p0[0].min(p1[0]).min(p2[0]).ceil().max(0.0);
        let maxx = p0[0].max(p1[0]).max(p2[0]).floor().min(wn - 1.0);
        let miny = p0[1].min(p1[1]).min(p2[1]).ceil().max(0.0);
        let maxy = p0[1].max(p1[1]).max(p2[1]).floor().min(hn - 1.0);
        if !(minx <= maxx && miny <= maxy) {
            return None;
        }
        let isign = area.signum();
        Some(Setup {
            e: [
                Edge::new(p1, p2, isign),
                Edge::new(p2, p0, isign),
                Edge::new(p0, p1, isign),
            ],
            x0: minx as u32,
            x1: maxx as u32,
            y0: miny as u32,
            y1: maxy as u32,
            inv_z: if perspective {
                st.z.map(|z| 1.0 / z)
            } else {
                [1.0; 3]
            },
            z: st.z,
            attr: st.attr,
            id: st.id,
            front: st.front,
            perspective,
        })
    }
}

/// Canonical edge: endpoints ordered by (y, x) so both triangles sharing it compute bitwise
/// negated edge functions.
#[derive(Clone, Copy)]
pub(crate) struct Edge {
    ax: f64,
    ay: f64,
    dx: f64,
    dy: f64,
    /// +1 or -1: orientation relative to the triangle interior.
    sign: f64,
    /// Whether a sample exactly on the edge belongs to the interior side.
    tie_inside: bool,
    /// `dx / dy` (0 for a horizontal edge): the edge's x per sample row, for row spans.
    slope: f64,
}

impl Edge {
    fn new(a: [f64; 2], b: [f64; 2], interior_sign: f64) -> Edge {
        let (a, b, flip) = if (a[1], a[0]) > (b[1], b[0]) {
            (b, a, -1.0)
        } else {
            (a, b, 1.0)
        };
        let dx = b[0] - a[0];
        let dy = b[1] - a[1];
        let sign = flip * interior_sign;
        // Perturbation (-1, -ε): sign of E' there is +1 if dy > 0, else (horizontal, dx > 0) -1.
        let tie = if dy > 0.0 { 1.0 } else { -1.0 };
        Edge {
            ax: a[0],
            ay: a[1],
            dx,
            dy,
            sign,
            tie_inside: tie * sign > 0.0,
            slope: if dy != 0.0 { dx / dy } else { 0.0 },
        }
    }
    /// Edge function, positive inside (negation by `sign` is exact, so shared edges stay
    /// bitwise antisymmetric).
    #[inline]
    pub(crate) fn eval(&self, x: f64, y: f64) -> f64 {
        self.sign * (self.dx * (y - self.ay) - self.dy * (x - self.ax))
    }
    /// The edge function as `(a, b, c)` with value `a x + b y + c` (the same function as
    /// [`Edge::eval`], up to rounding).
    pub(crate) fn plane(&self) -> [f64; 3] {
        [
            -self.sign * self.dy,
            self.sign * self.dx,
            self.sign * (self.dy * self.ax - self.dx * self.ay),
        ]
    }
    #[inline]
    pub(crate) fn inside(&self, v: f64) -> bool {
        (v > 0.0) | ((v == 0.0) & self.tie_inside)
    }
}

impl BandOut<'_> {
    /// Draws one triangle into the band; `FULL = false` keeps the depth alone (the other
    /// buffers are empty then).
    fn draw<const FULL: bool>(&mut self, su: &Setup) {
        let ya = su.y0.max(self.y0);
        let yb = su.y1.min(self.y1.saturating_sub(1));
        if ya > yb || self.y1 == 0 {
            return;
        }
        let [e0, e1, e2] = su.e;
        // The row's offset in the band's samples, `(ly / n) * row_pixels * spp + (ly % n) * n`
        // for band row `ly`, kept by steps (two integer divisions per row before).
        let mut rows = RowOffsets::new(ya - self.y0, self.n, self.row_pixels * self.spp);
        for sy in ya..=yb {
            let y = sy as f64;
            let row_off = rows.next_offset();
            let Some((lo, hi)) = su.row_cover(y) else {
                continue;
            };
            for sx in lo..=hi {
                let x = sx as f64;
                let q = [e0.eval(x, y), e1.eval(x, y), e2.eval(x, y)];
                let Some((depth, w)) = su.depth_weights(q) else {
                    continue;
                };
                let d32 = depth as f32;
                let idx = row_off + self.col_off[sx as usize];
                if let Some(c) = self.counts.as_deref_mut() {
                    c[idx] += 1;
                }
                if d32 < self.depth[idx] {
                    self.depth[idx] = d32;
                    if !FULL {
                        continue;
                    }
                    self.tri[idx] = su.id;
                    self.front[idx] = su.front;
                    let a = &su.attr;
                    self.bary[idx] = [
                        (w[0] * a[0][0] + w[1] * a[1][0] + w[2] * a[2][0]) as f32,
                        (w[0] * a[0][1] + w[1] * a[1][1] + w[2] * a[2][1]) as f32,
                        (w[0] * a[0][2] + w[1] * a[1][2] + w[2] * a[2][2]) as f32,
                    ];
                }
            }
        }
    }
}

/// Offsets of consecutive sample rows in a band's samples (pixel by pixel, `n x n` sub-samples
/// row-major inside a pixel): row `ly` starts at `(ly / n) * pixel_row + (ly % n) * n`.
pub(crate) struct RowOffsets {
    pixel_row_off: usize,
    sub: u32,
    n: u32,
    pixel_row: usize,
}

impl RowOffsets {
    /// From band row `ly`; `pixel_row` is the samples of one row of pixels.
    #[inline]
    pub(crate) fn new(ly: u32, n: u32, pixel_row: usize) -> RowOffsets {
        RowOffsets {
            pixel_row_off: (ly / n) as usize * pixel_row,
            sub: ly % n,
            n,
            pixel_row,
        }
    }

    /// The current row's offset; then steps to the next row.
    #[inline]
    pub(crate) fn next_offset(&mut self) -> usize {
        let off = self.pixel_row_off + (self.sub * self.n) as usize;
        self.sub += 1;
        if self.sub == self.n {
            self.sub = 0;
            self.pixel_row_off += self.pixel_row;
        }
        off
    }
}

/// Bytes a [`Raster`] takes per sub-sample (triangle, barycentrics, depth, facing).
pub const RASTER_BYTES_PER_SAMPLE: u64 = 21;

/// [`rasterize`] a strip of rows at a time, for images whose whole raster would take more
/// memory than a renderer should hold ([`RASTER_BYTES_PER_SAMPLE`] per sub-sample: 1.4 GB for a
/// 24-megapixel view at 4 x 4). The mesh is projected and binned once; each strip is scanned
/// alone, and its samples are bit for bit those of [`rasterize`] in the same rows (the scan
/// draws bands of 16 rows independently).
pub struct RasterStrips {
    scanner: Scanner,
    rows_per_strip: u32,
}

impl RasterStrips {
    /// Prepares `mesh` for `camera`, with strips of as many rows (a multiple of 16) as fit in
    /// `max_bytes` (at least 16).
    pub fn new(mesh: &Mesh, camera: &Camera, params: &RasterParams, max_bytes: u64) -> Self {
        let (n, tris) = prepared(mesh, camera, params);
        let scanner = Scanner::new(&tris, camera.width, camera.height, n, true);
        let row_bytes =
            (u64::from(camera.width) * u64::from(n * n) * RASTER_BYTES_PER_SAMPLE).max(1);
        let bands = (max_bytes / row_bytes / u64::from(BAND)).clamp(1, u64::from(u32::MAX / BAND));
        RasterStrips {
            scanner,
            rows_per_strip: bands as u32 * BAND,
        }
    }

    /// Number of strips (0 for an empty image).
    pub fn len(&self) -> usize {
        if self.scanner.width == 0 {
            return 0;
        }
        self.scanner.height.div_ceil(self.rows_per_strip) as usize
    }

    /// Whether there is no strip.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Strip `i`: its first image row, and a [`Raster`] of its rows (row `y` of the strip is
    /// image row `first + y`). The strip raster carries no triangle planes: it is for reading
    /// samples ([`crate::texels_to_pixels`], [`crate::rendered_texels`]), not for
    /// [`is_visible`] tests, which need the whole view.
    pub fn strip(&self, i: usize) -> (u32, Raster) {
        let per = (self.rows_per_strip / BAND) as usize;
        let bands = (i * per).min(self.scanner.bands())..((i + 1) * per).min(self.scanner.bands());
        let first = (bands.start as u32 * BAND).min(self.scanner.height);
        let last = (bands.end as u32 * BAND).min(self.scanner.height);
        let buf = self.scanner.scan_bands(bands, None, false);
        (
            first,
            Raster {
                width: self.scanner.width,
                height: last - first,
                n: self.scanner.n,
                tri: buf.tri,
                bary: buf.bary,
                depth: buf.depth,
                front: buf.front,
                planes: Vec::new(),
            },
        )
    }
}

/// Diagnostic: for every sub-sample (same layout as [`Raster`]), how many triangles cover it,
/// without a depth test (front and back faces, whatever `params.cull_back_faces`). A closed mesh
/// gives an even count everywhere.
pub fn coverage_counts(mesh: &Mesh, camera: &Camera, params: &RasterParams) -> Vec<u32> {
    let n = params.samples_per_axis.max(1);
    let tris = prepare_perspective(mesh, camera, n, params.near.max(1e-12));
    let mut counts = vec![0u32; camera.pixel_count() * (n * n) as usize];
    scan_impl(
        &tris,
        camera.width,
        camera.height,
        n,
        true,
        Some(&mut counts),
        false,
    );
    counts
}

/// Rasterizes `mesh` into `camera`'s image (see the module doc for conventions).
/// The depth buffer of [`rasterize`] alone (bit-identical to its [`Raster::depths`]), without
/// the other per-sample buffers: for shadow maps.
pub fn rasterize_depth(mesh: &Mesh, camera: &Camera, params: &RasterParams) -> Vec<f32> {
    let (n, tris) = prepared(mesh, camera, params);
    scan_depth(&tris, camera.width, camera.height, n, true)
}

pub fn rasterize(mesh: &Mesh, camera: &Camera, params: &RasterParams) -> Raster {
    let (n, tris) = prepared(mesh, camera, params);
    let buf = scan(&tris, camera.width, camera.height, n, true);
    let planes = mesh
        .triangles
        .iter()
        .map(|tri| {
            let c = tri.map(|v| camera.to_camera(&mesh.positions[v as usize]));
            let nrm = (c[1] - c[0]).cross(&(c[2] - c[0]));
            [nrm.x, nrm.y, nrm.z, -nrm.dot(&c[0].coords)]
        })
        .collect();
    Raster {
        width: camera.width,
        height: camera.height,
        n,
        tri: buf.tri,
        bary: buf.bary,
        depth: buf.depth,
        front: buf.front,
        planes,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Seeded triangles: small and large, slivers, vertices on sample centres (ties on edges),
    /// both windings, partly outside the image.
    fn triangles(count: usize, seed: u64) -> Vec<ScreenTri> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..count)
            .map(|i| {
                let c = [rng.random_range(-4.0..68.0), rng.random_range(-4.0..52.0)];
                let size = [0.7, 3.0, 12.0, 40.0][i % 4];
                let mut p = [[0.0; 2]; 3];
                for v in &mut p {
                    *v = [
                        c[0] + rng.random_range(-size..size),
                        c[1] + rng.random_range(-size..size),
                    ];
                    if i % 3 == 0 {
                        *v = v.map(|x: f64| x.round());
                    }
                }
                ScreenTri {
                    p,
                    z: [
                        rng.random_range(1.0..3.0),
                        rng.random_range(1.0..3.0),
                        rng.random_range(1.0..3.0),
                    ],
                    attr: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
                    id: i as u32,
                    front: true,
                }
            })
            .collect()
    }

    fn inside(su: &Setup, x: u32, y: u32) -> bool {
        let (x, y) = (f64::from(x), f64::from(y));
        su.e.iter().all(|e| e.inside(e.eval(x, y)))
    }

    #[test]
    fn row_cover_is_exactly_the_samples_inside() {
        let (w, h) = (64u32, 48u32);
        let mut rows = 0;
        for st in triangles(4000, 11) {
            let Some(su) = Setup::new(&st, f64::from(w), f64::from(h), true) else {
                continue;
            };
            for sy in su.y0..=su.y1 {
                let brute: Vec<u32> = (su.x0..=su.x1).filter(|&x| inside(&su, x, sy)).collect();
                let got: Vec<u32> = match su.row_cover(f64::from(sy)) {
                    Some((a, b)) => (a..=b).collect(),
                    None => Vec::new(),
                };
                assert_eq!(got, brute, "triangle {} row {sy}", st.id);
                rows += 1;
            }
        }
        assert!(rows > 10_000, "{rows} rows checked");
    }

    #[test]
    fn depths_at_chosen_samples_equal_the_dense_scan() {
        let (w, h) = (64u32, 48u32);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for (seed, perspective) in [(1, true), (2, false), (3, true)] {
            let tris = triangles(300, seed);
            let dense = scan_depth(&tris, w, h, 1, perspective);
            let pairs: Vec<(u32, u32)> = (0..900)
                .map(|_| (rng.random_range(0..w), rng.random_range(0..h)))
                .collect();
            let (chosen, index) = ChosenSamples::new(w, h, &pairs);
            let sparse = scan_depth_at(&tris, w, h, perspective, &chosen);
            let mut covered = 0;
            for (&(x, y), &k) in pairs.iter().zip(&index) {
                let d = dense[(y * w + x) as usize];
                assert_eq!(sparse[k].to_bits(), d.to_bits(), "sample ({x}, {y})");
                covered += usize::from(d.is_finite());
            }
            assert!(covered > 300, "{covered} covered samples");
        }
    }
}
