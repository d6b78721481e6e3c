//! Curved refinement of the capture mesh ([`MeshRefine`]): the decoded mesh split once, each new
//! vertex on its edge's PN curve ([`wavetex_geometry::refine_pn`]), so that a decimated mesh of
//! a smooth object lies on the object instead of cutting inside it.
//!
//! The file keeps the coarse mesh (`MESH`) and says how many levels to refine it by
//! (`Meta::mesh_refine`); encoder and decoder refine the same decoded mesh with the same
//! arithmetic, so the atlas, the fit and the residual all see the decoder's mesh. It costs no
//! mesh bytes; the atlas has four times the triangles (a few hundred bytes of `ATLS`).
//!
//! [`MeshRefine::Auto`] (the default) refines when the views' object masks say the refined mesh
//! is the better shape: over the pixels whose centre ray hits exactly one of the two meshes, the
//! refined one must disagree with the masks at no more than [`AUTO_MAX_MISMATCH_RATIO`] of the
//! coarse one's count, with at least [`AUTO_MIN_PIXELS`] such pixels per view on average. A mesh
//! the images were made from, or one whose flat faces are the object's, keeps its shape;
//! without masks nothing is refined.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use wavetex_capture::mask::{mask_path, object_mask_in, silhouette_of};
use wavetex_capture::Capture;
use wavetex_geometry::{refine_pn, Mesh, RefineParams};

use crate::Error;

/// Whether the decoded mesh is refined before everything else sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeshRefine {
    /// [`MeshRefine::Pn`] when [`auto_refine`] says the masks favour it, else
    /// [`MeshRefine::None`].
    #[default]
    Auto,
    /// The mesh as it is.
    None,
    /// Split once, new vertices on the PN edge curves.
    Pn,
}

/// The refined mesh may disagree with the masks on at most this fraction of the pixels the
/// coarse mesh disagrees on (among the pixels where the two differ).
pub const AUTO_MAX_MISMATCH_RATIO: f64 = 0.8;

/// Fewest pixels per view, on average, where the two meshes' silhouettes differ for
/// [`MeshRefine::Auto`] to refine: below it the refinement moves the outline by less than the
/// masks can tell.
pub const AUTO_MIN_PIXELS: f64 = 20.0;

/// What [`auto_refine`] measured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RefineChoice {
    /// Views with a mask file (the others are not counted).
    pub views_with_masks: usize,
    /// Pixels whose centre ray hits exactly one of the two meshes.
    pub differing_pixels: u64,
    /// Of those, the pixels where the coarse mesh disagrees with the mask.
    pub coarse_mismatch: u64,
    /// Of those, the pixels where the refined mesh disagrees with the mask.
    pub refined_mismatch: u64,
    /// Whether the mesh is refined.
    pub refined: bool,
}

/// `mesh` refined by `levels` levels (0: a copy), as encoder and decoder both do it, with
/// [`RefineParams::default`]'s crease angle (part of the file format).
pub fn refined_mesh(mesh: &Mesh, levels: u32) -> Result<Mesh, Error> {
    Ok(refine_pn(
        mesh,
        &RefineParams {
            levels,
            ..RefineParams::default()
        },
    )?)
}

/// Compares the silhouettes of `coarse` and `refined` with the capture's mask files (module doc).
pub fn auto_refine(
    capture: &Capture,
    coarse: &Mesh,
    refined: &Mesh,
) -> Result<RefineChoice, Error> {
    let closed = [coarse.is_closed_outward(), refined.is_closed_outward()];
    let counts: Vec<Option<(u64, u64, u64)>> = capture
        .views
        .par_iter()
        .map(|v| -> Result<Option<(u64, u64, u64)>, Error> {
            if !mask_path(&v.unfiltered_path).is_some_and(|p| p.is_file()) {
                return Ok(None);
            }
            let mask = object_mask_in(
                &v.unfiltered_path,
                &v.camera,
                coarse,
                capture.root.as_deref(),
            )?;
            let a = silhouette_of(coarse, closed[0], &v.camera);
            let b = silhouette_of(refined, closed[1], &v.camera);
            let (mut differ, mut ca, mut cb) = (0u64, 0u64, 0u64);
            for ((&m, &a), &b) in mask.iter().zip(&a).zip(&b) {
                if a != b {
                    differ += 1;
                    ca += u64::from(a != m);
                    cb += u64::from(b != m);
                }
            }
            Ok(Some((differ, ca, cb)))
        })
        .collect::<Result<_, _>>()?;
    let (mut views, mut differ, mut ca, mut cb) = (0usize, 0u64, 0u64, 0u64);
    for (d, a, b) in counts.into_iter().flatten() {
        views += 1;
        differ += d;
        ca += a;
        cb += b;
    }
    let refined = views > 0
        && differ as f64 >= AUTO_MIN_PIXELS * views as f64
        && (cb as f64) <= AUTO_MAX_MISMATCH_RATIO * ca as f64;
    Ok(RefineChoice {
        views_with_masks: views,
        differing_pixels: differ,
        coarse_mismatch: ca,
        refined_mismatch: cb,
        refined,
    })
}
