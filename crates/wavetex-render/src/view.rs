//! [`ModelView`]: the parts of a decoded model that rendering reads, borrowed, and the renderer
//! over them: per-texel model shading with cast shadows ([`crate::texels`]), the residual for the
//! condition ([`crate::relight`]) and rasterization ([`crate::raster`]).

use nalgebra::Point3;
use wavetex_geometry::{
    rendered_texels, texels_to_pixels, Atlas, Camera, Light, Mesh, RasterParams, RasterStrips,
};
use wavetex_reflectance::Parameters;

use crate::interp::Condition;
use crate::raster::Rendered;
use crate::relight::{add_residual, ResidualViews};
use crate::texels::{lit_mask, model_texels};

/// Most bytes of sub-sample raster [`ModelView::render`] holds at once: a larger view is
/// rasterized in strips of rows ([`RasterStrips`]), with the same samples.
pub const RASTER_STRIP_BYTES: u64 = 64 << 20;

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
/// with one view per entry of `conditions`: every view decoded (`[TexelViews]`) or
/// reconstructed on demand (any [`ResidualViews`], e.g. `dyn ResidualViews + Sync`).
#[derive(Debug)]
pub struct ModelView<'a, R: ?Sized> {
    /// The mesh (rasterized, and the shadow caster).
    pub mesh: &'a Mesh,
    /// The texel atlas on `mesh`.
    pub atlas: &'a Atlas,
    /// Reflectance parameters per texel.
    pub params: &'a Parameters,
    /// The captured conditions, in view order.
    pub conditions: &'a [Condition],
    /// Residual components.
    pub residual: &'a R,
}

/// The parts of a decoded model besides its residual.
#[derive(Debug, Clone, Copy)]
pub struct ModelParts<'a> {
    /// The mesh.
    pub mesh: &'a Mesh,
    /// The texel atlas on `mesh`.
    pub atlas: &'a Atlas,
    /// Reflectance parameters per texel.
    pub params: &'a Parameters,
    /// The captured conditions, in view order.
    pub conditions: &'a [Condition],
}

impl<'a, R: ?Sized> ModelView<'a, R> {
    /// The parts besides the residual.
    pub fn parts(&self) -> ModelParts<'a> {
        ModelParts {
            mesh: self.mesh,
            atlas: self.atlas,
            params: self.params,
            conditions: self.conditions,
        }
    }
}

impl<R: ?Sized> Clone for ModelView<'_, R> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<R: ?Sized> Copy for ModelView<'_, R> {}

impl<R: ResidualViews + ?Sized> ModelView<'_, R> {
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
        self.texel_values_where(cond, opts, None)
    }

    /// [`ModelView::texel_values`] where only the texels flagged in `texels` must be right: the
    /// residual of the others may be left out (an on-demand residual then reconstructs only the
    /// flagged ones).
    pub fn texel_values_where(
        &self,
        cond: &Condition,
        opts: &RenderOptions,
        texels: Option<&[bool]>,
    ) -> Vec<[f32; 3]> {
        let lit = self.lit_mask(&cond.light, opts.shadow_resolution);
        let (d, s) = model_texels(self.atlas, self.params, cond, &lit);
        let mut out: Vec<[f32; 3]> = d
            .iter()
            .zip(&s)
            .map(|(a, b)| [a[0] + b[0], a[1] + b[1], a[2] + b[2]])
            .collect();
        if opts.residual {
            add_residual(self, cond, &d, opts.shadow_resolution, texels, &mut out);
        }
        out
    }

    /// Renders the model for `camera` under `light` (`turntable_deg`: the turntable angle of the
    /// condition, if known, for the residual interpolation). The mesh is rasterized first, and
    /// the residual is asked for the texels of the patches the camera sees alone
    /// ([`wavetex_geometry::rendered_texels`]); the image is the same as rasterizing
    /// [`ModelView::texel_values`]. A view whose raster would exceed [`RASTER_STRIP_BYTES`] is
    /// rasterized twice, a strip at a time (once for the texels it reads, once for its
    /// pixels), so that memory stays bounded whatever the image size.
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
        let params = RasterParams {
            samples_per_axis: opts.samples_per_axis.max(1),
            ..RasterParams::default()
        };
        let strips = RasterStrips::new(self.mesh, camera, &params, RASTER_STRIP_BYTES);
        // Pass 1: the texels the view reads (a strip at a time; one strip is kept for pass 2).
        let mut visible = vec![false; self.atlas.texel_count];
        let mut kept = None;
        for i in 0..strips.len() {
            let (_, raster) = strips.strip(i);
            for (v, r) in visible.iter_mut().zip(rendered_texels(self.atlas, &raster)) {
                *v |= r;
            }
            if strips.len() == 1 {
                kept = Some(raster);
            }
        }
        let texels = self.texel_values_where(&cond, opts, Some(&visible));
        // Pass 2: the pixels, strip by strip.
        let n_px = camera.width as usize * camera.height as usize;
        let (mut rgb, mut alpha) = (Vec::with_capacity(n_px), Vec::with_capacity(n_px));
        for i in 0..strips.len() {
            let raster = match kept.take() {
                Some(r) => r,
                None => strips.strip(i).1,
            };
            let (c, a) = texels_to_pixels(self.atlas, &raster, &texels);
            rgb.extend(c);
            alpha.extend(a);
        }
        Rendered {
            width: camera.width,
            height: camera.height,
            rgb,
            alpha,
        }
    }
}
