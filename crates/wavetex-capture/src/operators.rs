//! Each view's unwrapping operator, kept between the solves of one build.
//!
//! A build solves every view against the same operator several times: the unwrapping
//! ([`crate::unwrap::unwrap_mesh_with`]), each round of the back-projection of the diffuse
//! observations and the residual's re-solve ([`crate::unwrap::solve_with_prior`]). The operator
//! of a view, its [`ViewOperator`] (the sub-sample raster made into the geometry crate's
//! [`SampleMatrix`], and the texels the view sees), depends on the mesh, the atlas, the camera
//! and the sub-samples per pixel alone; building it took three quarters of the operator work of
//! a spot-36 build (docs/RESULTS.md, "Build time: the views' operators kept"). [`ViewOperators`]
//! keeps each view's operator from its first use, within a byte budget: a view that does not fit
//! is rebuilt where it is used, as before, so the cache changes the time and memory of a build,
//! never its output.
//!
//! Its bytes are bounded twice: by the caller's budget, and, once the atlas is known, by an
//! eighth of the build's estimated peak ([`ViewOperators::fit_to_store`]: the kept operators
//! live while the observations do, so they add to the peak of every stage), or
//! [`MIN_KEPT_BYTES`] where that is more.
//!
//! The cache is keyed by a fingerprint of the mesh, the atlas and the sub-sample count, and
//! each slot by one of its camera: a call with other inputs builds its operator afresh and
//! leaves the cache as it was.

use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};

use wavetex_geometry::{visible_texels, Atlas, Camera, Mesh, SampleMatrix};

/// One view's operator: the pixels-by-texels matrix and the texels the view sees.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewOperator {
    /// `A` of the unwrapping's least squares (one row per pixel).
    pub matrix: SampleMatrix,
    /// Per texel: visible in the view ([`wavetex_geometry::visible_texels`]).
    pub visible: Vec<bool>,
}

impl ViewOperator {
    /// Rasterizes `camera` at `samples_per_axis` and builds the operator of `mesh` on `atlas`.
    pub fn build(mesh: &Mesh, atlas: &Atlas, camera: &Camera, samples_per_axis: u32) -> Self {
        let (raster, matrix) = crate::unwrap::view_operator(mesh, atlas, camera, samples_per_axis);
        let visible = visible_texels(atlas, camera, &raster);
        ViewOperator { matrix, visible }
    }

    /// Heap bytes the operator holds.
    pub fn heap_bytes(&self) -> u64 {
        self.matrix.heap_bytes() as u64 + self.visible.len() as u64
    }
}

/// Bytes of operators a cache may keep whatever the size of the build (within its budget).
pub const MIN_KEPT_BYTES: u64 = 64 << 20;

/// Divisor of the build's estimated peak that kept operators may take
/// ([`ViewOperators::fit_to_store`]).
pub const STORE_SHARE: u64 = 8;

/// One slot: the camera's fingerprint and the operator.
type Slot = Mutex<Option<(u64, Arc<ViewOperator>)>>;

/// Per view of a capture, its [`ViewOperator`] from its first use, within `max_bytes` (module
/// doc). Shared between worker threads; each view's operator is the same whichever thread
/// builds it.
pub struct ViewOperators {
    slots: Vec<Slot>,
    key: Mutex<Option<u64>>,
    max_bytes: u64,
    limit: AtomicU64,
    used: AtomicU64,
    built: AtomicU64,
    reused: AtomicU64,
}

impl std::fmt::Debug for ViewOperators {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ViewOperators")
            .field("views", &self.slots.len())
            .field("max_bytes", &self.max_bytes)
            .field("limit", &self.limit_bytes())
            .field("used", &self.used.load(Ordering::Relaxed))
            .field("built", &self.built.load(Ordering::Relaxed))
            .field("reused", &self.reused.load(Ordering::Relaxed))
            .finish()
    }
}

/// A copy starts empty, with the same budget.
impl Clone for ViewOperators {
    fn clone(&self) -> Self {
        ViewOperators::new(self.slots.len(), self.max_bytes)
    }
}

impl ViewOperators {
    /// An empty cache for `views` views that keeps at most `max_bytes` of operators (0: none),
    /// and at most [`MIN_KEPT_BYTES`] until [`ViewOperators::fit_to_store`] says more.
    pub fn new(views: usize, max_bytes: u64) -> Self {
        ViewOperators {
            slots: (0..views).map(|_| Mutex::new(None)).collect(),
            key: Mutex::new(None),
            max_bytes,
            limit: AtomicU64::new(max_bytes.min(MIN_KEPT_BYTES)),
            used: AtomicU64::new(0),
            built: AtomicU64::new(0),
            reused: AtomicU64::new(0),
        }
    }

    /// Sets the bytes kept to at most an eighth of the estimated peak of a build of
    /// `texel_views` texel-views ([`crate::unwrap::TEXEL_VIEW_PEAK_BYTES`] each), or
    /// [`MIN_KEPT_BYTES`] where that is more, within the budget given to
    /// [`ViewOperators::new`]. Operators kept already stay.
    pub fn fit_to_store(&self, texel_views: u64) {
        let share = texel_views.saturating_mul(crate::unwrap::TEXEL_VIEW_PEAK_BYTES) / STORE_SHARE;
        self.limit.store(
            self.max_bytes.min(share.max(MIN_KEPT_BYTES)),
            Ordering::Relaxed,
        );
    }

    /// The bytes the cache may keep now.
    pub fn limit_bytes(&self) -> u64 {
        self.limit.load(Ordering::Relaxed)
    }

    /// A cache that keeps nothing: every call builds its operator.
    pub fn none() -> Self {
        ViewOperators::new(0, 0)
    }

    /// The operator of view `view` seen by `camera`: the kept one when the inputs are those it
    /// was built from, else built (and kept when it fits the budget).
    pub fn get(
        &self,
        view: usize,
        mesh: &Mesh,
        atlas: &Atlas,
        camera: &Camera,
        samples_per_axis: u32,
    ) -> Arc<ViewOperator> {
        let build = || Arc::new(ViewOperator::build(mesh, atlas, camera, samples_per_axis));
        let limit = self.limit_bytes();
        let Some(slot) = self.slots.get(view).filter(|_| limit > 0) else {
            self.built.fetch_add(1, Ordering::Relaxed);
            return build();
        };
        let key = fingerprint(mesh, atlas, samples_per_axis);
        {
            let mut k = self.key.lock().unwrap_or_else(PoisonError::into_inner);
            match *k {
                None => *k = Some(key),
                Some(old) if old != key => {
                    self.built.fetch_add(1, Ordering::Relaxed);
                    return build();
                }
                Some(_) => {}
            }
        }
        let cam = camera_fingerprint(camera);
        let mut s = slot.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some((c, op)) = s.as_ref() {
            if *c == cam {
                self.reused.fetch_add(1, Ordering::Relaxed);
                return Arc::clone(op);
            }
        }
        let op = build();
        self.built.fetch_add(1, Ordering::Relaxed);
        if s.is_none() {
            let bytes = op.heap_bytes();
            let fits = self
                .used
                .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |u| {
                    u.checked_add(bytes).filter(|&t| t <= limit)
                })
                .is_ok();
            if fits {
                *s = Some((cam, Arc::clone(&op)));
            }
        }
        op
    }

    /// Drops every kept operator (the budget is free again; later calls build and keep anew).
    pub fn clear(&self) {
        for s in &self.slots {
            *s.lock().unwrap_or_else(PoisonError::into_inner) = None;
        }
        *self.key.lock().unwrap_or_else(PoisonError::into_inner) = None;
        self.used.store(0, Ordering::Relaxed);
    }

    /// Bytes of the operators kept now.
    pub fn kept_bytes(&self) -> u64 {
        self.used.load(Ordering::Relaxed)
    }

    /// Operators built so far, and calls answered with a kept one.
    pub fn counts(&self) -> (u64, u64) {
        (
            self.built.load(Ordering::Relaxed),
            self.reused.load(Ordering::Relaxed),
        )
    }
}

/// Fingerprint of what an operator depends on besides the camera (never leaves the process):
/// the counts, and at most about 4,096 evenly spaced entries of each array, so that it costs
/// the same whatever the mesh's size (it guards against a cache handed other inputs, not
/// against a mesh edited in place).
fn fingerprint(mesh: &Mesh, atlas: &Atlas, samples_per_axis: u32) -> u64 {
    fn spaced<T>(v: &[T]) -> impl Iterator<Item = &T> {
        v.iter().step_by((v.len() / 4096).max(1))
    }
    let mut h = DefaultHasher::new();
    samples_per_axis.hash(&mut h);
    (mesh.triangles.len(), mesh.positions.len()).hash(&mut h);
    for t in spaced(&mesh.triangles) {
        t.hash(&mut h);
    }
    for p in spaced(&mesh.positions) {
        for c in p.coords.iter() {
            c.to_bits().hash(&mut h);
        }
    }
    (atlas.texel_count, atlas.patches.len()).hash(&mut h);
    for p in spaced(&atlas.patches) {
        (p.size, p.first_texel, p.tris).hash(&mut h);
    }
    h.finish()
}

fn camera_fingerprint(camera: &Camera) -> u64 {
    let mut h = DefaultHasher::new();
    format!("{camera:?}").hash(&mut h);
    h.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};
    use wavetex_geometry::AtlasParams;

    fn scene() -> (Mesh, Atlas, Vec<Camera>) {
        // An octahedron, outward winding.
        let pos = vec![
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(-1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(0.0, -1.0, 0.0),
            Point3::new(0.0, 0.0, 1.0),
            Point3::new(0.0, 0.0, -1.0),
        ];
        let tris = vec![
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        let mesh = Mesh::from_triangles(pos, tris).expect("mesh");
        let cams: Vec<Camera> = (0..3)
            .map(|k| {
                let a = f64::from(k) * 0.7;
                Camera::look_at(
                    64,
                    64,
                    60.0,
                    Point3::new(3.0 * a.cos(), 0.5, 3.0 * a.sin()),
                    Point3::origin(),
                    Vector3::y(),
                )
            })
            .collect();
        let atlas = Atlas::build(&mesh, &cams, &AtlasParams::default());
        (mesh, atlas, cams)
    }

    #[test]
    fn a_kept_operator_is_the_one_built_and_the_budget_holds() {
        let (mesh, atlas, cams) = scene();
        let fresh: Vec<ViewOperator> = cams
            .iter()
            .map(|c| ViewOperator::build(&mesh, &atlas, c, 4))
            .collect();
        let all: u64 = fresh.iter().map(ViewOperator::heap_bytes).sum();
        // Room for two of the three.
        let ops = ViewOperators::new(3, all - fresh[2].heap_bytes().min(all) / 2);
        for round in 0..3 {
            for (v, c) in cams.iter().enumerate() {
                let op = ops.get(v, &mesh, &atlas, c, 4);
                assert_eq!(*op, fresh[v], "round {round}, view {v}");
            }
        }
        assert!(ops.kept_bytes() <= all - fresh[2].heap_bytes().min(all) / 2);
        let (built, reused) = ops.counts();
        assert_eq!(built + reused, 9);
        assert!(reused >= 4, "reused {reused}");
        assert!(built >= 3, "built {built}");
    }

    #[test]
    fn other_inputs_are_built_afresh_and_not_kept() {
        let (mesh, atlas, cams) = scene();
        let ops = ViewOperators::new(3, u64::MAX);
        let a = ops.get(0, &mesh, &atlas, &cams[0], 4);
        // Another camera in the same slot, other sub-samples, another mesh: built afresh.
        let b = ops.get(0, &mesh, &atlas, &cams[1], 4);
        assert_eq!(*b, ViewOperator::build(&mesh, &atlas, &cams[1], 4));
        let c = ops.get(0, &mesh, &atlas, &cams[0], 2);
        assert_eq!(*c, ViewOperator::build(&mesh, &atlas, &cams[0], 2));
        let moved = Mesh::from_triangles(
            mesh.positions.iter().map(|p| p * 1.01).collect(),
            mesh.triangles.clone(),
        )
        .expect("mesh");
        let d = ops.get(0, &moved, &atlas, &cams[0], 4);
        assert_eq!(*d, ViewOperator::build(&moved, &atlas, &cams[0], 4));
        // The first one is still the one kept.
        let again = ops.get(0, &mesh, &atlas, &cams[0], 4);
        assert!(Arc::ptr_eq(&a, &again));
        ops.clear();
        assert_eq!(ops.kept_bytes(), 0);
        assert_eq!(*ops.get(0, &mesh, &atlas, &cams[0], 4), *a);
        // The limit: 64 MiB until the store is known, then an eighth of the estimated peak
        // (or 64 MiB where that is more), never above the budget.
        assert_eq!(ops.limit_bytes(), MIN_KEPT_BYTES);
        ops.fit_to_store(100_000_000);
        assert_eq!(
            ops.limit_bytes(),
            100_000_000 * crate::unwrap::TEXEL_VIEW_PEAK_BYTES / STORE_SHARE
        );
        ops.fit_to_store(10);
        assert_eq!(ops.limit_bytes(), MIN_KEPT_BYTES);
        let small = ViewOperators::new(3, 1000);
        small.fit_to_store(100_000_000);
        assert_eq!(small.limit_bytes(), 1000);
        // A cache of no bytes keeps nothing.
        let none = ViewOperators::none();
        let e = none.get(0, &mesh, &atlas, &cams[0], 4);
        assert_eq!(*e, *a);
        assert_eq!(none.kept_bytes(), 0);
    }
}
