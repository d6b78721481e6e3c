//! [`ModelView`]: the parts of a decoded model that rendering reads, borrowed, and the renderer
//! over them: per-texel model shading with cast shadows ([`crate::texels`]), the residual for the
//! condition ([`crate::relight`]) and rasterization ([`crate::raster`]).

use nalgebra::Point3;
use wavetex_geometry::{Atlas, Camera, Light, Mesh};
use wavetex_reflectance::Parameters;

use crate::interp::Condition;
use crate::raster::{render_texel_values, Rendered};
use crate::relight::{add_residual, ResidualViews};
use crate::texels::{lit_mask, model_texels};

/// Options of [`ModelView::render`] and [`ModelView::texel_values`].
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    /// Add the decoded residual (off: the reflection model alone).
    pub residual: bool,
    /// Sub-samples per pixel axis (antialiasing, like the photographs).
    pub samples_per_axis: u32,
    /// Shadow map resolution.
    pub shadow_resolution: u32,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            residual: true,
            samples_per_axis: 4,
            shadow_resolution: 1024,
        }
    }
}

/// A decoded model as the renderer reads it. `params`, every residual view and the values it
/// renders have one entry per texel of `atlas`; `residual` holds the components (summed), each
/// with one view per entry of `conditions`.
#[derive(Debug, Clone, Copy)]
pub struct ModelView<'a, R> {
    /// The mesh (rasterized, and the shadow caster).
    pub mesh: &'a Mesh,
    /// The texel atlas on `mesh`.
    pub atlas: &'a Atlas,
    /// Reflectance parameters per texel.
    pub params: &'a Parameters,
    /// The captured conditions, in view order.
    pub conditions: &'a [Condition],
    /// Residual components.
    pub residual: &'a [R],
}

impl<R: ResidualViews> ModelView<'_, R> {
    /// Centre of the object (directions for residual interpolation are measured from here).
    pub fn center(&self) -> Point3<f64> {
        self.mesh.bounding_sphere().0
    }

    /// Per texel: lit by `light` or in cast shadow ([`lit_mask`]).
    pub fn lit_mask(&self, light: &Light, resolution: u32) -> Vec<bool> {
        lit_mask(self.mesh, self.atlas, light, resolution)
    }

    /// Texel radiance (diffuse + specular model, plus the blended residual when
    /// `opts.residual`) for a condition.
    pub fn texel_values(&self, cond: &Condition, opts: &RenderOptions) -> Vec<[f32; 3]> {
        let lit = self.lit_mask(&cond.light, opts.shadow_resolution);
        let (d, s) = model_texels(self.atlas, self.params, cond, &lit);
        let mut out: Vec<[f32; 3]> = d
            .iter()
            .zip(&s)
            .map(|(a, b)| [a[0] + b[0], a[1] + b[1], a[2] + b[2]])
            .collect();
        if opts.residual {
            add_residual(self, cond, &d, opts.shadow_resolution, &mut out);
        }
        out
    }

    /// Renders the model for `camera` under `light` (`turntable_deg`: the turntable angle of the
    /// condition, if known, for the residual interpolation).
    pub fn render(
        &self,
        camera: &Camera,
        light: &Light,
        turntable_deg: Option<f64>,
        opts: &RenderOptions,
    ) -> Rendered {
        let cond = Condition {
            camera_center: camera.center(),
            light: *light,
            turntable_deg,
        };
        let texels = self.texel_values(&cond, opts);
        render_texel_values(
            self.mesh,
            self.atlas,
            camera,
            &texels,
            opts.samples_per_axis,
        )
    }
}
