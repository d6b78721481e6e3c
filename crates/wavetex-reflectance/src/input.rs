//! Input of the fit: per-texel geometry, per-view conditions, the separated observations in the
//! layout `[view * n_texels + texel]`, and the surface neighbour graph; plus validation.

use nalgebra::{Point3, Vector3};
use wavetex_geometry::Light;

/// Errors of fitting and model rendering, classified by cause.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    /// An input array or value is inconsistent (wrong length, index out of range, ...).
    #[error("invalid input in `{field}`: {reason}")]
    InvalidInput {
        /// Name of the offending field, e.g. `graph.offsets[12]`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A size exceeds what can be addressed.
    #[error("limit exceeded: {what}")]
    Limit {
        /// Which size overflowed.
        what: String,
    },
}

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> FitError {
    FitError::InvalidInput {
        field: field.into(),
        reason: reason.into(),
    }
}

/// Acquisition condition of one view: where the camera was and how the object was lit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewCondition {
    /// Camera centre in world coordinates.
    pub camera_center: Point3<f64>,
    /// The light of this view, in world coordinates.
    pub light: Light,
}

/// Surface adjacency of texels in CSR form: the neighbours of texel `t` are
/// `neighbors[offsets[t]..offsets[t + 1]]`. Expected symmetric; built across patch borders
/// through the mesh adjacency, not from the atlas layout.
#[derive(Debug, Clone, Copy)]
pub struct TexelGraph<'a> {
    /// `n_texels + 1` non-decreasing offsets into `neighbors`, first 0, last `neighbors.len()`.
    pub offsets: &'a [u32],
    /// Neighbour texel indices.
    pub neighbors: &'a [u32],
}

impl<'a> TexelGraph<'a> {
    /// Neighbours of texel `t` (valid only after [`TexelGraph::validate`]).
    pub(crate) fn of(&self, t: usize) -> &'a [u32] {
        let a = self.offsets[t] as usize;
        let b = self.offsets[t + 1] as usize;
        &self.neighbors[a..b]
    }

    /// Checks the CSR structure against `n_texels`.
    pub fn validate(&self, n_texels: usize) -> Result<(), FitError> {
        if self.offsets.len() != n_texels + 1 {
            return Err(invalid(
                "graph.offsets",
                format!(
                    "length {} != n_texels + 1 = {}",
                    self.offsets.len(),
                    n_texels + 1
                ),
            ));
        }
        if self.offsets[0] != 0 {
            return Err(invalid("graph.offsets[0]", "must be 0"));
        }
        for (i, w) in self.offsets.windows(2).enumerate() {
            if w[1] < w[0] {
                return Err(invalid(
                    format!("graph.offsets[{}]", i + 1),
                    "offsets must be non-decreasing",
                ));
            }
        }
        if self.offsets[n_texels] as usize != self.neighbors.len() {
            return Err(invalid(
                format!("graph.offsets[{n_texels}]"),
                format!("last offset != neighbors length {}", self.neighbors.len()),
            ));
        }
        if let Some(i) = self.neighbors.iter().position(|&k| k as usize >= n_texels) {
            return Err(invalid(
                format!("graph.neighbors[{i}]"),
                format!(
                    "texel index {} out of range (n_texels = {n_texels})",
                    self.neighbors[i]
                ),
            ));
        }
        Ok(())
    }
}

/// Everything the fit needs, as plain borrowed arrays. Per-observation arrays use the layout
/// `[view * n_texels + texel]`.
#[derive(Debug, Clone, Copy)]
pub struct FitInput<'a> {
    /// Texel centres in world coordinates.
    pub positions: &'a [Point3<f64>],
    /// Texel normals (unit; re-normalised internally, degenerate ones make the texel unobserved).
    pub normals: &'a [Vector3<f64>],
    /// Per view: camera centre and light.
    pub views: &'a [ViewCondition],
    /// Diffuse component, linear radiance.
    pub diffuse: &'a [[f32; 3]],
    /// Specular component, linear radiance, signed (noise).
    pub specular: &'a [[f32; 3]],
    /// Observation weight; 0 = unobserved (occluded, outside the image, saturated).
    pub weight: &'a [f32],
    /// `false` = texel in cast shadow in that view.
    pub lit: &'a [bool],
    /// Surface neighbours of the texels.
    pub graph: TexelGraph<'a>,
}

impl FitInput<'_> {
    /// Number of texels.
    pub fn n_texels(&self) -> usize {
        self.positions.len()
    }

    /// Number of views.
    pub fn n_views(&self) -> usize {
        self.views.len()
    }

    /// Checks that all lengths agree and the graph is well formed.
    pub fn validate(&self) -> Result<(), FitError> {
        let n = self.n_texels();
        if self.normals.len() != n {
            return Err(invalid(
                "normals",
                format!("length {} != positions length {n}", self.normals.len()),
            ));
        }
        let m = self
            .views
            .len()
            .checked_mul(n)
            .ok_or_else(|| FitError::Limit {
                what: format!(
                    "views ({}) x texels ({n}) overflows usize",
                    self.views.len()
                ),
            })?;
        if n > u32::MAX as usize {
            return Err(FitError::Limit {
                what: format!("{n} texels exceed the u32 index range of the graph"),
            });
        }
        for (name, len) in [
            ("diffuse", self.diffuse.len()),
            ("specular", self.specular.len()),
            ("weight", self.weight.len()),
            ("lit", self.lit.len()),
        ] {
            if len != m {
                return Err(invalid(
                    name,
                    format!("length {len} != views x texels = {m}"),
                ));
            }
        }
        self.graph.validate(n)
    }
}
