//! The triangle-patch atlas: every mesh triangle maps to texels of a square patch.
//!
//! # Layout
//!
//! A patch is an `s x s` square of texels holding two triangles `A` and `B` (or `A` alone).
//! Texel `(i, j)` (`i` = column, `j` = row) has its centre at `(u, v) = ((i + 0.5) / s,
//! (j + 0.5) / s)` in the unit square. Texels with `i + j <= s - 1` belong to `A` (the
//! anti-diagonal texels, whose centres lie exactly on `u + v = 1`, go to `A`: `s (s + 1) / 2`
//! texels); the other `s (s - 1) / 2` belong to `B`. Each triangle has three corner roles, `apex`,
//! `P`, `Q` (local vertex indices):
//!
//! * `A`: barycentrics `(apex, P, Q) = (1 - u - v, u, v)`: corner `(0,0)` is `A`'s apex, `(1,0)` is
//!   `P`, `(0,1)` is `Q`.
//! * `B`: barycentrics `(apex, P, Q) = (u + v - 1, 1 - v, 1 - u)`: corner `(1,1)` is `B`'s apex.
//!
//! When `A` and `B` share a mesh edge (a *joined* pair) the diagonal is that edge: `P`, `Q` are the
//! shared vertices (`A`'s apex is the vertex opposite the shared edge, `P`/`Q` follow it in `A`'s
//! winding) and both triangles map them to the same corners, so values are continuous across the
//! diagonal. Otherwise (pairs of leftover triangles of one size class, or a triangle alone) every
//! triangle uses apex = local vertex 0, `P` = 1, `Q` = 2 under [`Pairing::Neighbours`], or under
//! [`Pairing::Shape`] (the default) apex = its [`best_apex`] (the vertex whose corner the right
//! angle distorts least) and `P`, `Q` the next two in its winding; a lone triangle's `B` half is
//! unused (texel triangle `u32::MAX`, position and normal mirrored from `A` across the diagonal).
//!
//! The smallest class, `s = 1`, is one texel for two triangles: its centre `(0.5, 0.5)` lies on
//! the diagonal, so it belongs to `A` and `B` reads it across the diagonal. A `1 x 1` patch
//! therefore only ever holds a joined pair (its texel sits at the midpoint of the shared edge) or
//! a triangle alone (its texel at the centroid); leftovers of that class are never paired.
//!
//! Texels are numbered patch by patch, row-major inside a patch, so a patch's texels are
//! contiguous. Sizes come from a few classes so that patches of one class have one shape; a
//! triangle's class is the smallest whose `s^2 / 2` texels reach `texels_per_pixel` times the
//! triangle's largest visible footprint (pixels) over the views. Pairing is a deterministic greedy
//! matching on the dual graph among triangles of the same class (preferring the neighbour with
//! the fewest free same-class neighbours). A triangle left over then joins a free neighbour of the
//! nearest other class, and the pair takes the larger size; what is still left over is paired
//! with the other leftovers of its class (except in class 1, where it stays alone).
//!
//! A join fixes each triangle's apex (opposite the shared edge), and the patch's right angle at a
//! sharp corner stretches the texel grid: the map from texels to the surface is anisotropic
//! (the ratio of its singular values, [`apex_anisotropy`]), so texels crowd along one direction
//! and thin out along the other. Under [`Pairing::Shape`] a join is only made when the two
//! triangles' anisotropies across the shared edge sum to at most [`JOIN_SLACK`] times the sum of
//! their best ones (class 1 excepted in the same-class round: one texel has no direction), and the
//! neighbours are tried in order of that sum; a triangle left unjoined takes its best apex. On
//! spot-36-coarse the area-weighted median anisotropy falls from 2.55 to 1.93 (90th percentile
//! 5.65 to 3.70; `examples/atlas_aniso`), on spot-36 from 1.69 to 1.38 (docs/RESULTS.md).
//! Patches are ordered by size, then by `A`'s index. [`AtlasLayout`] (per patch: size, `A`, `B`)
//! rebuilds the identical atlas from the mesh with [`Atlas::from_layout`].

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::camera::Camera;
use crate::error::GeometryError;
use crate::mesh::Mesh;
use crate::raster::{rasterize, RasterParams};

/// Largest patch side accepted by [`Atlas::from_layout`].
pub const MAX_PATCH_SIZE: u32 = 256;
/// Largest texel count accepted by [`Atlas::from_layout`].
pub const MAX_TEXELS: usize = 1 << 30;

/// Parameters of [`Atlas::build`].
#[derive(Debug, Clone, PartialEq)]
pub struct AtlasParams {
    /// Force one patch size for all triangles (`--patch-size`); at least 2.
    pub patch_size: Option<u32>,
    /// Target texels per pixel of each triangle's largest projected visible footprint. Default
    /// [`DEFAULT_TEXELS_PER_PIXEL`] (the pipeline's, chosen by rate-distortion). The sum of
    /// per-triangle maximum footprints is about 4x the mean object pixels per view on a
    /// turntable capture, so 0.4 lands below 3 texels per object pixel overall (spot-36: 2.56).
    pub texels_per_pixel: f64,
    /// Allowed square sizes (each at least 1). Default `[1, 2, 3, 4, 5, 6, 8, 12, 16]`: the odd
    /// sizes give finer steps at the low end, where most triangles of a real capture sit, and
    /// size 1 (one texel per joined pair) keeps triangles of a pixel or less from costing two
    /// texels each (spot-36: round trip 3.20 -> 2.52 at 3 texels per object pixel).
    pub classes: Vec<u32>,
    /// Sub-samples per pixel axis used to measure footprints.
    pub footprint_samples: u32,
    /// The pairing and corner rule. Default [`Pairing::Shape`].
    pub pairing: Pairing,
}

/// Default atlas density (texels per pixel of each triangle's largest footprint). Chosen by the
/// rate-distortion measurement of whole models (`docs/RESULTS.md`, "Atlas density after the
/// silhouette change"). Once the silhouette pixels are fitted (the unwrapping's
/// `Silhouette::CaptureBackground`), the resampling floor no longer hides the texel density: on
/// spot-36, 0.5 / 0.67 / 0.8 / 1.0 / 1.3 / 1.7 need 60.1 / 46.8 / 45.6 / 46.0 / 47.3 / 51.6 KB at
/// input RMSE 3.3, spot-36-coarse at RMSE 4 - / 56.7 / 53.5 / 49.0 / 51.0 / 52.6 KB, and relit and
/// novel views improve with density; 1.0 also gains on three synthetic captures of other shapes
/// (the torus at RMSE 3.3: 17.9 -> 15.7 KB; spotmesh at 3.0: 42.3 -> 30.9 KB) and costs 4% on the
/// noisy 8-bit one at RMSE 5 (more texels carry more noise). About 1.3x the texels of 0.67.
/// Before the silhouette change 0.55, 0.6 and 0.67 gave the same bytes within 1% and 0.67 was
/// kept for its relit views.
pub const DEFAULT_TEXELS_PER_PIXEL: f64 = 1.0;

impl Default for AtlasParams {
    fn default() -> Self {
        AtlasParams {
            patch_size: None,
            texels_per_pixel: DEFAULT_TEXELS_PER_PIXEL,
            classes: vec![1, 2, 3, 4, 5, 6, 8, 12, 16],
            footprint_samples: 2,
            pairing: Pairing::Shape,
        }
    }
}

/// One square patch of the atlas.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Patch {
    /// Side length in texels.
    pub size: u32,
    /// Index of the patch's texel `(0, 0)`; its `size^2` texels follow row-major.
    pub first_texel: usize,
    /// Triangles `A` and `B` (`u32::MAX` when `A` is alone).
    pub tris: [u32; 2],
}

/// Serialisable description of one patch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PatchLayout {
    /// Side length in texels.
    pub size: u32,
    /// Triangle `A`.
    pub tri_a: u32,
    /// Triangle `B`, `u32::MAX` for none.
    pub tri_b: u32,
}

/// Everything needed to rebuild an [`Atlas`] from its mesh, without cameras.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct AtlasLayout {
    /// Patches in atlas order.
    pub patches: Vec<PatchLayout>,
    /// The corner rule of unjoined triangles (absent in a serialized layout: the old rule,
    /// [`Pairing::Neighbours`]).
    #[serde(default = "Pairing::legacy")]
    pub pairing: Pairing,
}

/// How [`pair_layout`] joins triangles and how [`Atlas`] places an unjoined triangle's corners
/// (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Pairing {
    /// Any same-class neighbour; an unjoined triangle's apex is its local vertex 0. The rule of
    /// every model file written before `Shape` (the run-coded atlas and the class-coded stream
    /// with first byte 2).
    Neighbours,
    /// Joins that distort little, neighbours tried by distortion; an unjoined triangle's apex is
    /// its [`best_apex`]. The default.
    Shape,
}

impl Pairing {
    /// [`Pairing::Neighbours`], the rule of layouts that do not say.
    pub fn legacy() -> Pairing {
        Pairing::Neighbours
    }
}

/// Largest ratio of a join's anisotropy sum to the two triangles' best sum that
/// [`Pairing::Shape`] accepts. On spot-36-coarse 1.1 / 1.25 / 1.5 give median anisotropies 1.83 /
/// 1.93 / 2.08 and 477 / 524 / 573 joined pairs; 1.25 keeps most joins (a join is continuous across
/// its diagonal) for most of the gain.
pub const JOIN_SLACK: f64 = 1.25;

/// Anisotropy (ratio of the singular values, at least 1) of the affine map that puts local vertex
/// `apex` of triangle `t` on a patch's right-angle corner and the other two on the ends of its
/// diagonal; infinite for a degenerate triangle.
pub fn apex_anisotropy(mesh: &Mesh, t: usize, apex: usize) -> f64 {
    let pts = mesh.triangle_points(t);
    let a = pts[apex % 3];
    let (e1, e2) = (pts[(apex + 1) % 3] - a, pts[(apex + 2) % 3] - a);
    // Singular values squared of [e1 e2]: the eigenvalues of its Gram matrix.
    let (g11, g12, g22) = (e1.dot(&e1), e1.dot(&e2), e2.dot(&e2));
    let half_trace = (g11 + g22) / 2.0;
    let det = (g11 * g22 - g12 * g12).max(0.0);
    let disc = (half_trace * half_trace - det).max(0.0).sqrt();
    let (l1, l2) = (half_trace + disc, half_trace - disc);
    if !(l2 > 0.0 && l1.is_finite()) {
        return f64::INFINITY;
    }
    (l1 / l2).sqrt()
}

/// The local vertex of triangle `t` whose placement on the patch's right angle distorts least
/// ([`apex_anisotropy`]; ties to the lowest index).
pub fn best_apex(mesh: &Mesh, t: usize) -> usize {
    let mut best = (f64::INFINITY, 0);
    for k in 0..3 {
        let a = apex_anisotropy(mesh, t, k);
        if a < best.0 {
            best = (a, k);
        }
    }
    best.1
}

/// Where a triangle lives in the atlas.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TriSlot {
    /// Patch index.
    pub patch: u32,
    /// 0 for `A`, 1 for `B`.
    pub slot: u8,
    /// Local vertex indices of the `apex`, `P`, `Q` roles.
    pub corners: [u8; 3],
    /// Whether the patch's two triangles share the diagonal edge.
    pub joined: bool,
}

/// Surface neighbourhood of texels in CSR form.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TexelGraph {
    /// `neighbors[offsets[t]..offsets[t + 1]]` are texel `t`'s neighbours (sorted).
    pub offsets: Vec<u32>,
    /// Concatenated neighbour lists.
    pub neighbors: Vec<u32>,
}

impl TexelGraph {
    /// Neighbours of texel `t`.
    pub fn neighbors_of(&self, t: usize) -> &[u32] {
        &self.neighbors[self.offsets[t] as usize..self.offsets[t + 1] as usize]
    }
}

/// The triangle-patch atlas (see the module doc for the layout).
#[derive(Debug, Clone, PartialEq)]
pub struct Atlas {
    /// Patches in texel order.
    pub patches: Vec<Patch>,
    /// Total number of texels (including unused halves of lone patches).
    pub texel_count: usize,
    texel_tri: Vec<u32>,
    texel_bary: Vec<[f64; 3]>,
    texel_pos: Vec<Point3<f64>>,
    texel_nrm: Vec<Vector3<f64>>,
    tri_slots: Vec<TriSlot>,
    tri_normals: Vec<Vector3<f64>>,
    tri_vertices: Vec<[u32; 3]>,
    mesh_neighbors: Vec<[u32; 3]>,
    footprints: Vec<f64>,
    classes: Option<TriangleClasses>,
    pairing: Pairing,
}

/// Whether texel `(i, j)` of a size-`s` patch belongs to triangle `A`.
#[inline]
pub fn texel_in_a(i: u32, j: u32, s: u32) -> bool {
    i + j < s
}

/// Patch coordinates `(u, v)` of barycentrics `b` of a triangle in `slot`.
#[inline]
pub fn bary_to_uv(slot: &TriSlot, b: [f64; 3]) -> (f64, f64) {
    let bp = b[slot.corners[1] as usize];
    let bq = b[slot.corners[2] as usize];
    if slot.slot == 0 {
        (bp, bq)
    } else {
        (1.0 - bq, 1.0 - bp)
    }
}

/// Barycentrics of patch coordinates `(u, v)` for a triangle in `slot`.
#[inline]
pub fn uv_to_bary(slot: &TriSlot, u: f64, v: f64) -> [f64; 3] {
    let (a, p, q) = if slot.slot == 0 {
        (1.0 - u - v, u, v)
    } else {
        (u + v - 1.0, 1.0 - v, 1.0 - u)
    };
    let mut b = [0.0; 3];
    b[slot.corners[0] as usize] = a;
    b[slot.corners[1] as usize] = p;
    b[slot.corners[2] as usize] = q;
    b
}

fn layout_err(field: String, message: impl Into<String>) -> GeometryError {
    GeometryError::InvalidLayout {
        field,
        message: message.into(),
    }
}

impl Atlas {
    /// Builds the atlas for `mesh`, sizing triangles from their footprints in `cameras`.
    pub fn build(mesh: &Mesh, cameras: &[Camera], params: &AtlasParams) -> Atlas {
        let footprints = triangle_footprints(mesh, cameras, params.footprint_samples.max(1));
        let classes = plan_classes(&footprints, params);
        let layout = pair_layout(mesh, &classes);
        let mut atlas = Self::construct(mesh, &layout);
        atlas.footprints = footprints;
        atlas.classes = Some(classes);
        atlas
    }

    /// Rebuilds the atlas whose triangles have classes `classes` ([`pair_layout`]), validated
    /// against `mesh`: one class per triangle, indices in range, sizes ascending in
    /// `1..=MAX_PATCH_SIZE`. The texel count is checked by [`Atlas::from_layout`]; callers that
    /// must bound it first use [`pair_layout`] and count the layout's texels.
    pub fn from_classes(mesh: &Mesh, classes: &TriangleClasses) -> Result<Atlas, GeometryError> {
        Self::check_classes(mesh, classes)?;
        let mut atlas = Self::from_layout(mesh, &pair_layout(mesh, classes))?;
        atlas.classes = Some(classes.clone());
        Ok(atlas)
    }

    /// Validates `classes` for `mesh` (see [`Atlas::from_classes`]).
    pub fn check_classes(mesh: &Mesh, classes: &TriangleClasses) -> Result<(), GeometryError> {
        let nt = mesh.triangles.len();
        if classes.sizes.is_empty() || classes.sizes.len() > usize::from(u8::MAX) {
            return Err(layout_err(
                "classes".into(),
                format!("{} size classes (1..=255 allowed)", classes.sizes.len()),
            ));
        }
        for (k, w) in classes.sizes.iter().enumerate() {
            if *w < 1 || *w > MAX_PATCH_SIZE || (k > 0 && classes.sizes[k - 1] >= *w) {
                return Err(layout_err(
                    format!("classes[{k}]"),
                    format!("{w}: sizes must ascend within 1..={MAX_PATCH_SIZE}"),
                ));
            }
        }
        if classes.class_of.len() != nt {
            return Err(layout_err(
                "class_of".into(),
                format!("{} entries for {nt} triangles", classes.class_of.len()),
            ));
        }
        if let Some(t) = classes
            .class_of
            .iter()
            .position(|&c| usize::from(c) >= classes.sizes.len())
        {
            return Err(layout_err(
                format!("class_of[{t}]"),
                format!("class {} of {}", classes.class_of[t], classes.sizes.len()),
            ));
        }
        Ok(())
    }

    /// The triangles' size classes this atlas was paired from (`None` for an atlas rebuilt from
    /// an explicit layout).
    pub fn classes(&self) -> Option<&TriangleClasses> {
        self.classes.as_ref()
    }

    /// Rebuilds the atlas described by `layout` (validated against `mesh`).
    pub fn from_layout(mesh: &Mesh, layout: &AtlasLayout) -> Result<Atlas, GeometryError> {
        let nt = mesh.triangles.len();
        let mut seen = vec![false; nt];
        let mut texels = 0usize;
        let mut neighbors: Option<Vec<[u32; 3]>> = None;
        for (k, p) in layout.patches.iter().enumerate() {
            if p.size < 1 || p.size > MAX_PATCH_SIZE {
                return Err(layout_err(
                    format!("patches[{k}].size"),
                    format!("{} is outside 1..={MAX_PATCH_SIZE}", p.size),
                ));
            }
            texels += (p.size * p.size) as usize;
            if texels > MAX_TEXELS {
                return Err(layout_err(
                    format!("patches[{k}].size"),
                    format!("more than {MAX_TEXELS} texels in total"),
                ));
            }
            for (name, t, optional) in [("tri_a", p.tri_a, false), ("tri_b", p.tri_b, true)] {
                if optional && t == u32::MAX {
                    continue;
                }
                let field = format!("patches[{k}].{name}");
                if t as usize >= nt {
                    return Err(layout_err(
                        field,
                        format!("{t} but the mesh has {nt} triangles"),
                    ));
                }
                if seen[t as usize] {
                    return Err(layout_err(field, format!("triangle {t} appears twice")));
                }
                seen[t as usize] = true;
            }
            if p.size == 1 && p.tri_b != u32::MAX {
                let nb = neighbors.get_or_insert_with(|| mesh.triangle_neighbors());
                if !nb[p.tri_a as usize].contains(&p.tri_b) {
                    return Err(layout_err(
                        format!("patches[{k}].tri_b"),
                        format!(
                            "triangles {} and {} share no edge, so they cannot share a 1 x 1 patch",
                            p.tri_a, p.tri_b
                        ),
                    ));
                }
            }
        }
        if let Some(t) = seen.iter().position(|&s| !s) {
            return Err(layout_err(
                "patches".into(),
                format!("triangle {t} is in no patch"),
            ));
        }
        Ok(Self::construct(mesh, layout))
    }

    /// The layout that rebuilds this atlas with [`Atlas::from_layout`].
    pub fn layout(&self) -> AtlasLayout {
        AtlasLayout {
            patches: self
                .patches
                .iter()
                .map(|p| PatchLayout {
                    size: p.size,
                    tri_a: p.tris[0],
                    tri_b: p.tris[1],
                })
                .collect(),
            pairing: self.pairing,
        }
    }

    fn construct(mesh: &Mesh, layout: &AtlasLayout) -> Atlas {
        let nt = mesh.triangles.len();
        let mesh_neighbors = mesh.triangle_neighbors();
        let mut tri_slots = vec![
            TriSlot {
                patch: u32::MAX,
                slot: 0,
                corners: [0, 1, 2],
                joined: false,
            };
            nt
        ];
        let mut patches = Vec::with_capacity(layout.patches.len());
        let mut first = 0usize;
        for (k, pl) in layout.patches.iter().enumerate() {
            let (a, b) = (pl.tri_a, pl.tri_b);
            let shared = if b == u32::MAX {
                None
            } else {
                (0..3).find(|&e| mesh_neighbors[a as usize][e] == b)
            };
            match shared {
                Some(e) => {
                    let ta = mesh.triangles[a as usize];
                    let (gp, gq) = (ta[(e + 1) % 3], ta[(e + 2) % 3]);
                    let tb = mesh.triangles[b as usize];
                    let lp = tb.iter().position(|&v| v == gp).unwrap_or(1) as u8;
                    let lq = tb.iter().position(|&v| v == gq).unwrap_or(2) as u8;
                    let apex_b = 3 - lp - lq;
                    tri_slots[a as usize] = TriSlot {
                        patch: k as u32,
                        slot: 0,
                        corners: [e as u8, ((e + 1) % 3) as u8, ((e + 2) % 3) as u8],
                        joined: true,
                    };
                    tri_slots[b as usize] = TriSlot {
                        patch: k as u32,
                        slot: 1,
                        corners: [apex_b, lp, lq],
                        joined: true,
                    };
                }
                None => {
                    let corners = |t: u32| -> [u8; 3] {
                        match layout.pairing {
                            Pairing::Neighbours => [0, 1, 2],
                            Pairing::Shape => {
                                let k = best_apex(mesh, t as usize) as u8;
                                [k, (k + 1) % 3, (k + 2) % 3]
                            }
                        }
                    };
                    tri_slots[a as usize] = TriSlot {
                        patch: k as u32,
                        slot: 0,
                        corners: corners(a),
                        joined: false,
                    };
                    if b != u32::MAX {
                        tri_slots[b as usize] = TriSlot {
                            patch: k as u32,
                            slot: 1,
                            corners: corners(b),
                            joined: false,
                        };
                    }
                }
            }
            patches.push(Patch {
                size: pl.size,
                first_texel: first,
                tris: [a, b],
            });
            first += (pl.size * pl.size) as usize;
        }
        let texel_count = first;
        let mut texel_tri = vec![u32::MAX; texel_count];
        let mut texel_bary = vec![[0.0; 3]; texel_count];
        let mut texel_pos = vec![Point3::origin(); texel_count];
        let mut texel_nrm = vec![Vector3::z(); texel_count];
        for p in &patches {
            let s = p.size;
            let sf = s as f64;
            for j in 0..s {
                for i in 0..s {
                    let t = p.first_texel + (j * s + i) as usize;
                    let (u, v) = ((i as f64 + 0.5) / sf, (j as f64 + 0.5) / sf);
                    let in_a = texel_in_a(i, j, s);
                    let owner = if in_a { p.tris[0] } else { p.tris[1] };
                    let (tri, uu, vv) = if owner == u32::MAX {
                        (p.tris[0], 1.0 - v, 1.0 - u)
                    } else {
                        (owner, u, v)
                    };
                    let b = if s == 1 && p.tris[1] == u32::MAX {
                        [1.0 / 3.0; 3]
                    } else {
                        uv_to_bary(&tri_slots[tri as usize], uu, vv)
                    };
                    texel_tri[t] = owner;
                    texel_bary[t] = b;
                    texel_pos[t] = mesh.point_at(tri as usize, b);
                    texel_nrm[t] = mesh.normal_at(tri as usize, b);
                }
            }
        }
        let tri_normals = (0..nt).map(|t| mesh.face_normal(t)).collect();
        Atlas {
            patches,
            texel_count,
            texel_tri,
            texel_bary,
            texel_pos,
            texel_nrm,
            tri_slots,
            tri_normals,
            tri_vertices: mesh.triangles.clone(),
            mesh_neighbors,
            footprints: Vec::new(),
            classes: None,
            pairing: layout.pairing,
        }
    }

    /// 3-D point of texel `t`.
    pub fn texel_position(&self, t: usize) -> Point3<f64> {
        self.texel_pos[t]
    }
    /// Interpolated smooth normal (unit) of texel `t`.
    pub fn texel_normal(&self, t: usize) -> Vector3<f64> {
        self.texel_nrm[t]
    }
    /// Triangle of texel `t` (`u32::MAX` for the unused half of a lone patch).
    pub fn texel_triangle(&self, t: usize) -> u32 {
        self.texel_tri[t]
    }
    /// Barycentrics of texel `t` with respect to its triangle's vertices 0, 1, 2.
    pub fn texel_barycentric(&self, t: usize) -> [f64; 3] {
        self.texel_bary[t]
    }
    /// Whether texel `t` belongs to a triangle.
    pub fn is_texel_used(&self, t: usize) -> bool {
        self.texel_tri[t] != u32::MAX
    }
    /// Flat per-texel positions.
    pub fn texel_positions(&self) -> &[Point3<f64>] {
        &self.texel_pos
    }
    /// Flat per-texel normals.
    pub fn texel_normals(&self) -> &[Vector3<f64>] {
        &self.texel_nrm
    }
    /// Flat per-texel triangles.
    pub fn texel_triangles(&self) -> &[u32] {
        &self.texel_tri
    }
    /// Unit face normal of mesh triangle `t`.
    pub fn triangle_normal(&self, t: usize) -> Vector3<f64> {
        self.tri_normals[t]
    }
    /// Vertex indices of mesh triangle `t` (`[u32::MAX; 3]` when out of range).
    pub fn triangle_vertices(&self, t: usize) -> [u32; 3] {
        self.tri_vertices.get(t).copied().unwrap_or([u32::MAX; 3])
    }
    /// Placement of mesh triangle `t`.
    pub fn triangle_slot(&self, t: usize) -> &TriSlot {
        &self.tri_slots[t]
    }
    /// Number of mesh triangles covered.
    pub fn triangle_count(&self) -> usize {
        self.tri_slots.len()
    }
    /// Per triangle, its largest visible footprint over the views in pixels (empty when the atlas
    /// came from a layout).
    pub fn footprints(&self) -> &[f64] {
        &self.footprints
    }
    /// Number of texels that belong to a triangle.
    pub fn used_texel_count(&self) -> usize {
        self.texel_tri.iter().filter(|&&t| t != u32::MAX).count()
    }
    /// `texel_count / mean_object_pixels` (mean object pixels per view).
    pub fn texels_per_object_pixel(&self, mean_object_pixels: f64) -> f64 {
        self.texel_count as f64 / mean_object_pixels
    }
    /// Number of patches whose two triangles share the diagonal edge.
    pub fn joined_pair_count(&self) -> usize {
        self.patches
            .iter()
            .filter(|p| p.tris[1] != u32::MAX && self.tri_slots[p.tris[0] as usize].joined)
            .count()
    }
    /// `(size, number of patches)` for each size present, ascending.
    pub fn class_histogram(&self) -> Vec<(u32, usize)> {
        let mut h: Vec<(u32, usize)> = Vec::new();
        for p in &self.patches {
            match h.iter_mut().find(|(s, _)| *s == p.size) {
                Some(e) => e.1 += 1,
                None => h.push((p.size, 1)),
            }
        }
        h.sort_unstable();
        h
    }
    /// Triangle owning texel `(i, j)` of patch `p`.
    pub fn patch_texel_triangle(&self, p: &Patch, i: u32, j: u32) -> u32 {
        if texel_in_a(i, j, p.size) {
            p.tris[0]
        } else {
            p.tris[1]
        }
    }

    /// Each texel's surface neighbours (symmetric; see the module doc of [`crate::atlas`]): grid
    /// neighbours of the same triangle or across a joined diagonal, and across every other mesh
    /// edge the nearest (3-D) texel of the edge-adjacent triangle for each border texel.
    pub fn texel_graph(&self) -> TexelGraph {
        let nt = self.tri_slots.len();
        let mut tri_tex_off = vec![0usize; nt + 1];
        for &t in &self.texel_tri {
            if t != u32::MAX {
                tri_tex_off[t as usize + 1] += 1;
            }
        }
        for k in 0..nt {
            tri_tex_off[k + 1] += tri_tex_off[k];
        }
        let mut fill = tri_tex_off.clone();
        let mut tri_tex = vec![0u32; tri_tex_off[nt]];
        for (x, &t) in self.texel_tri.iter().enumerate() {
            if t != u32::MAX {
                tri_tex[fill[t as usize]] = x as u32;
                fill[t as usize] += 1;
            }
        }
        let mut pairs: Vec<(u32, u32)> = Vec::new();
        for p in &self.patches {
            let s = p.size;
            let joined = p.tris[1] != u32::MAX && self.tri_slots[p.tris[0] as usize].joined;
            for j in 0..s {
                for i in 0..s {
                    let a = p.first_texel + (j * s + i) as usize;
                    let ta = self.texel_tri[a];
                    if ta == u32::MAX {
                        continue;
                    }
                    for (di, dj) in [(1, 0), (0, 1)] {
                        let (i2, j2) = (i + di, j + dj);
                        if i2 >= s || j2 >= s {
                            continue;
                        }
                        let b = p.first_texel + (j2 * s + i2) as usize;
                        let tb = self.texel_tri[b];
                        if tb == ta || (joined && tb != u32::MAX) {
                            pairs.push((a as u32, b as u32));
                        }
                    }
                }
            }
        }
        for t in 0..nt {
            let slot = self.tri_slots[t];
            let p = &self.patches[slot.patch as usize];
            let s = p.size;
            for k in 0..3u8 {
                if slot.joined && k == slot.corners[0] {
                    continue;
                }
                let nb = self.mesh_neighbors[t][k as usize];
                if nb == u32::MAX {
                    continue;
                }
                let role = slot.corners.iter().position(|&c| c == k).unwrap_or(0);
                // A triangle without texels of its own (`B` of a 1 x 1 patch) reads its
                // partner's texel, on either side of the edge.
                let nb_owner = |n: u32| -> u32 {
                    let sl = self.tri_slots[n as usize];
                    let pp = &self.patches[sl.patch as usize];
                    if pp.size == 1 {
                        pp.tris[0]
                    } else {
                        n
                    }
                };
                let own = nb_owner(t as u32);
                let nbo = nb_owner(nb);
                let cands = &tri_tex[tri_tex_off[nbo as usize]..tri_tex_off[nbo as usize + 1]];
                for j in 0..s {
                    for i in 0..s {
                        let x = p.first_texel + (j * s + i) as usize;
                        if self.texel_tri[x] != own {
                            continue;
                        }
                        let border = s == 1
                            || match (slot.slot, role) {
                                (0, 0) => i + j == s - 1,
                                (0, 1) => i == 0,
                                (0, _) => j == 0,
                                (_, 0) => i + j == s,
                                (_, 1) => j == s - 1,
                                (_, _) => i == s - 1,
                            };
                        if !border {
                            continue;
                        }
                        let px = self.texel_pos[x];
                        let mut best = (f64::INFINITY, u32::MAX);
                        for &c in cands {
                            let d = (self.texel_pos[c as usize] - px).norm_squared();
                            if d < best.0 {
                                best = (d, c);
                            }
                        }
                        if best.1 != u32::MAX {
                            pairs.push((x as u32, best.1));
                        }
                    }
                }
            }
        }
        let mut adj: Vec<(u32, u32)> = Vec::with_capacity(pairs.len() * 2);
        for (a, b) in pairs {
            if a != b {
                adj.push((a, b));
                adj.push((b, a));
            }
        }
        adj.par_sort_unstable();
        adj.dedup();
        let mut offsets = vec![0u32; self.texel_count + 1];
        for &(a, _) in &adj {
            offsets[a as usize + 1] += 1;
        }
        for k in 0..self.texel_count {
            offsets[k + 1] += offsets[k];
        }
        TexelGraph {
            offsets,
            neighbors: adj.into_iter().map(|(_, b)| b).collect(),
        }
    }
}

/// Per triangle, the largest number of front-facing visible pixels (sub-sample hits / n^2) over
/// the views.
pub fn triangle_footprints(mesh: &Mesh, cameras: &[Camera], samples: u32) -> Vec<f64> {
    let nt = mesh.triangles.len();
    let params = RasterParams {
        samples_per_axis: samples,
        ..RasterParams::default()
    };
    let per_view: Vec<Vec<u32>> = cameras
        .par_iter()
        .map(|cam| {
            let r = rasterize(mesh, cam, &params);
            let mut c = vec![0u32; nt];
            for (&t, &f) in r.triangles().iter().zip(r.front_facing()) {
                if t != u32::MAX && f {
                    c[t as usize] += 1;
                }
            }
            c
        })
        .collect();
    let inv = 1.0 / (samples * samples) as f64;
    let mut out = vec![0.0f64; nt];
    for c in &per_view {
        for (o, &v) in out.iter_mut().zip(c) {
            *o = o.max(v as f64 * inv);
        }
    }
    out
}

/// Size classes of a layout: the allowed patch sizes (ascending, distinct) and per triangle the
/// index of the class its footprint asks for, before pairing ([`pair_layout`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TriangleClasses {
    /// Patch sizes, ascending, distinct, each in `1..=MAX_PATCH_SIZE`.
    pub sizes: Vec<u32>,
    /// Per triangle an index into `sizes`.
    pub class_of: Vec<u8>,
    /// How [`pair_layout`] pairs them.
    pub pairing: Pairing,
}

/// Chooses sizes and pairs triangles (see the module doc): [`plan_classes`] then [`pair_layout`].
pub fn plan_layout(mesh: &Mesh, footprints: &[f64], params: &AtlasParams) -> AtlasLayout {
    let mut tc = plan_classes(footprints, params);
    tc.class_of.resize(mesh.triangles.len(), 0);
    pair_layout(mesh, &tc)
}

/// Per triangle the smallest class whose `s^2 / 2` texels reach `texels_per_pixel` times its
/// footprint (the largest class when none does).
pub fn plan_classes(footprints: &[f64], params: &AtlasParams) -> TriangleClasses {
    let nt = footprints.len();
    let mut classes: Vec<u32> = match params.patch_size {
        Some(s) => vec![s.clamp(2, MAX_PATCH_SIZE)],
        None => params
            .classes
            .iter()
            .map(|&c| c.clamp(1, MAX_PATCH_SIZE))
            .collect(),
    };
    if classes.is_empty() {
        classes.push(4);
    }
    classes.sort_unstable();
    classes.dedup();
    let tpp = if params.texels_per_pixel.is_finite() {
        params.texels_per_pixel.max(0.0)
    } else {
        1.5
    };
    classes.truncate(u8::MAX as usize);
    let class_of: Vec<u8> = (0..nt)
        .map(|t| {
            let target = tpp * footprints.get(t).copied().unwrap_or(0.0);
            classes
                .iter()
                .position(|&c| (c * c) as f64 * 0.5 >= target)
                .unwrap_or(classes.len() - 1) as u8
        })
        .collect();
    TriangleClasses {
        sizes: classes,
        class_of,
        pairing: params.pairing,
    }
}

/// Pairs the triangles of `mesh` given their classes, under the rule `tc.pairing` (module doc;
/// deterministic: the same classes give the same layout, which is how a decoder rebuilds an atlas
/// from the classes alone). `classes` must
/// be valid for `mesh` (one entry per triangle, indices into non-empty `sizes`;
/// [`Atlas::from_classes`] checks).
pub fn pair_layout(mesh: &Mesh, tc: &TriangleClasses) -> AtlasLayout {
    let nt = mesh.triangles.len();
    let classes = &tc.sizes;
    let class_of: Vec<usize> = tc.class_of.iter().map(|&c| usize::from(c)).collect();
    let nbrs = mesh.triangle_neighbors();
    let shape = tc.pairing == Pairing::Shape;
    // Under `Shape`: the anisotropy sum of joining `t` and its neighbour `n` (apexes opposite
    // the shared edge), and whether it is within the slack of their best corners.
    let best: Vec<f64> = if shape {
        (0..nt)
            .map(|t| apex_anisotropy(mesh, t, best_apex(mesh, t)))
            .collect()
    } else {
        Vec::new()
    };
    let join_cost = |t: usize, n: usize| -> f64 {
        let e = (0..3).find(|&e| nbrs[t][e] == n as u32).unwrap_or(0);
        let (ta, tb) = (mesh.triangles[t], mesh.triangles[n]);
        let (ga, gb) = (ta[(e + 1) % 3], ta[(e + 2) % 3]);
        let apex_n = (0..3).find(|&k| tb[k] != ga && tb[k] != gb).unwrap_or(0);
        apex_anisotropy(mesh, t, e) + apex_anisotropy(mesh, n, apex_n)
    };
    let acceptable = |t: usize, n: usize, cost: f64| cost <= JOIN_SLACK * (best[t] + best[n]);
    let mut mate = vec![u32::MAX; nt];
    let free_same = |t: usize, mate: &[u32]| -> usize {
        nbrs[t]
            .iter()
            .filter(|&&n| {
                n != u32::MAX && mate[n as usize] == u32::MAX && class_of[n as usize] == class_of[t]
            })
            .count()
    };
    // The free neighbour of `t` with the smallest `(key(n), n)`; `key` returns `None` to skip.
    let best_free = |t: usize, mate: &[u32], key: &dyn Fn(usize) -> Option<usize>| -> Option<u32> {
        nbrs[t]
            .iter()
            .filter(|&&n| n != u32::MAX && n as usize != t && mate[n as usize] == u32::MAX)
            .filter_map(|&n| key(n as usize).map(|k| (k, n)))
            .min()
            .map(|(_, n)| n)
    };
    for t in 0..nt {
        if mate[t] != u32::MAX {
            continue;
        }
        let same = |n: usize| {
            if class_of[n] != class_of[t] {
                return None;
            }
            if !shape {
                return Some(free_same(n, &mate));
            }
            let cost = join_cost(t, n);
            // By the cost in steps of 1/8, then by the free neighbours as before (ordering by
            // the free neighbours first measured the same on jittered spheres).
            ((class_of[t] == 0 && classes[0] == 1) || acceptable(t, n, cost))
                .then(|| (cost * 8.0).min(1e6) as usize * 16 + free_same(n, &mate).min(15))
        };
        if let Some(n) = best_free(t, &mate, &same) {
            mate[t] = n;
            mate[n as usize] = t as u32;
        }
    }
    // A triangle left without a same-class partner joins a free neighbour of the nearest other
    // class, and the pair takes the larger size: a joined pair is continuous across its diagonal
    // and shares its per-patch values between neighbours, where a leftover pair would join two
    // unrelated places of the surface.
    let mut joint = class_of.clone();
    for t in 0..nt {
        if mate[t] != u32::MAX {
            continue;
        }
        let nearest = |n: usize| {
            (!shape || acceptable(t, n, join_cost(t, n))).then(|| class_of[n].abs_diff(class_of[t]))
        };
        if let Some(n) = best_free(t, &mate, &nearest) {
            mate[t] = n;
            mate[n as usize] = t as u32;
            let c = class_of[t].max(class_of[n as usize]);
            joint[t] = c;
            joint[n as usize] = c;
        }
    }
    let class_of = joint;
    let mut patches: Vec<PatchLayout> = Vec::new();
    let mut pending: Vec<Option<u32>> = vec![None; classes.len()];
    for t in 0..nt {
        let m = mate[t];
        let size = classes[class_of[t]];
        if m != u32::MAX {
            if (m as usize) > t {
                patches.push(PatchLayout {
                    size,
                    tri_a: t as u32,
                    tri_b: m,
                });
            }
            continue;
        }
        if size == 1 {
            // One texel cannot serve two triangles that do not meet: a leftover stays alone.
            patches.push(PatchLayout {
                size,
                tri_a: t as u32,
                tri_b: u32::MAX,
            });
            continue;
        }
        match pending[class_of[t]].take() {
            Some(a) => patches.push(PatchLayout {
                size,
                tri_a: a,
                tri_b: t as u32,
            }),
            None => pending[class_of[t]] = Some(t as u32),
        }
    }
    for (c, p) in pending.iter().enumerate() {
        if let Some(a) = p {
            patches.push(PatchLayout {
                size: classes[c],
                tri_a: *a,
                tri_b: u32::MAX,
            });
        }
    }
    patches.sort_by_key(|p| (p.size, p.tri_a));
    AtlasLayout {
        patches,
        pairing: tc.pairing,
    }
}
