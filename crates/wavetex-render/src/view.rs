//! [`ModelView`]: the parts of a decoded model that rendering reads, borrowed, and the renderer
//! over them: per-texel model shading with cast shadows ([`crate::texels`]), the residual for the
//! condition ([`crate::relight`]) and rasterization ([`crate::raster`]).

use nalgebra::Point3;
use wavetex_geometry::{
    rasterize_visibility, rendered_texels, texels_to_pixels, Atlas, Camera, Light, Mesh,
    RasterParams, RasterStrips, ShadowParams, VISIBILITY_BYTES_PER_SAMPLE,
};
use wavetex_reflectance::Parameters;

use crate::interp::Condition;
use crate::raster::Rendered;
use crate::relight::{add_residual, CapturedShading, ResidualViews};
use crate::texels::{lit_mask, lit_mask_where, model_texels};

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
    /// Skip the triangles that face away from the camera, and from the light in shadow maps
    /// ([`RasterParams::cull_back_faces`]), where the camera (the light) is outside the mesh's
    /// bounding sphere. Only for a closed, outward-oriented mesh ([`Mesh::is_closed_outward`]),
    /// whose images it leaves the same but for depth ties; default off.
    pub cull_back_faces: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            residual: true,
            samples_per_axis: 4,
            shadow_resolution: 1024,
            cull_back_faces: false,
        }
    }
}

impl RenderOptions {
    /// The shadow maps' parameters.
    pub fn shadow_params(&self) -> ShadowParams {
        ShadowParams {
            resolution: self.shadow_resolution,
            cull_back_faces: self.cull_back_faces,
            ..ShadowParams::default()
        }
    }

    /// The view's raster parameters for `camera` of a mesh bounded by `sphere` (`(centre,
    /// radius)`): back faces culled only with [`RenderOptions::cull_back_faces`] and the camera
    /// outside the sphere.
    pub fn raster_params(&self, camera: &Camera, sphere: (Point3<f64>, f64)) -> RasterParams {
        RasterParams {
            samples_per_axis: self.samples_per_axis.max(1),
            cull_back_faces: self.cull_back_faces && (camera.center() - sphere.0).norm() > sphere.1,
            ..RasterParams::default()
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
    /// A cache of the captured conditions' shading for relighting, kept by a caller that
    /// renders this model many times (the viewer); `None` computes it per rendering.
    pub captured: Option<&'a CapturedShading>,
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
        // Texels nobody reads are left unlit: their shading is skipped (zero).
        let lit = lit_mask_where(
            self.mesh,
            self.atlas,
            &cond.light,
            &opts.shadow_params(),
            texels,
        );
        let (d, s) = model_texels(self.atlas, self.params, cond, &lit);
        let mut out: Vec<[f32; 3]> = d
            .iter()
            .zip(&s)
            .map(|(a, b)| [a[0] + b[0], a[1] + b[1], a[2] + b[2]])
            .collect();
        if opts.residual {
            add_residual(self, cond, &d, &opts.shadow_params(), texels, &mut out);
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
        let params = opts.raster_params(camera, self.mesh.bounding_sphere());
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

    /// [`ModelView::render`] for interactive display (the viewer): the view rasterized into a
    /// visibility buffer and each pixel whose sub-samples see one triangle shaded once
    /// ([`wavetex_geometry::msaa`]); the same coverage, and colours within a texel's variation
    /// of [`ModelView::render`]'s, about three times as fast (docs/RESULTS.md, "Viewer frames"). A view whose visibility buffer would
    /// exceed [`RASTER_STRIP_BYTES`] is drawn by [`ModelView::render`].
    pub fn render_interactive(
        &self,
        camera: &Camera,
        light: &Light,
        turntable_deg: Option<f64>,
        opts: &RenderOptions,
    ) -> Rendered {
        let n = opts.samples_per_axis.max(1);
        if !fits_visibility_buffer(camera, n) {
            return self.render(camera, light, turntable_deg, opts);
        }
        let cond = Condition {
            camera_center: camera.center(),
            light: *light,
            turntable_deg,
        };
        let vis = rasterize_visibility(
            self.mesh,
            camera,
            &opts.raster_params(camera, self.mesh.bounding_sphere()),
        );
        let visible = vis.rendered_texels(self.atlas);
        let texels = self.texel_values_where(&cond, opts, Some(&visible));
        let (rgb, alpha) = vis.texels_to_pixels(self.atlas, &texels);
        Rendered {
            width: camera.width,
            height: camera.height,
            rgb,
            alpha,
        }
    }
}

/// Whether a [`wavetex_geometry::VisibilityBuffer`] of `camera` with `n x n` sub-samples stays
/// within [`RASTER_STRIP_BYTES`].
pub(crate) fn fits_visibility_buffer(camera: &Camera, n: u32) -> bool {
    (camera.pixel_count() as u64)
        .saturating_mul(u64::from(n) * u64::from(n))
        .saturating_mul(VISIBILITY_BYTES_PER_SAMPLE)
        <= RASTER_STRIP_BYTES
}
