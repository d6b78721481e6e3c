//! Texel values to an image: rasterize the mesh with sub-pixel coverage and splat the texel
//! values through the atlas ([`wavetex_geometry::texels_to_pixels`]).

use wavetex_geometry::{rasterize, Atlas, Camera, Mesh, RasterParams};

/// A rendered view: linear RGB premultiplied by coverage, and the coverage.
#[derive(Debug, Clone, PartialEq)]
pub struct Rendered {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Linear RGB times coverage (composite: `rgb + (1 - alpha) * background`).
    pub rgb: Vec<[f32; 3]>,
    /// Coverage per pixel.
    pub alpha: Vec<f32>,
}

/// Rasterizes texel values (one per texel of `atlas`) into a view of `camera` with `n x n`
/// sub-samples per pixel (`n` of 0 counts as 1).
pub fn render_texel_values(
    mesh: &Mesh,
    atlas: &Atlas,
    camera: &Camera,
    texels: &[[f32; 3]],
    n: u32,
) -> Rendered {
    let raster = rasterize(
        mesh,
        camera,
        &RasterParams {
            samples_per_axis: n.max(1),
            ..RasterParams::default()
        },
    );
    let (rgb, alpha) = wavetex_geometry::texels_to_pixels(atlas, &raster, texels);
    Rendered {
        width: camera.width,
        height: camera.height,
        rgb,
        alpha,
    }
}

/// [`render_texel_values`] for interactive display: a visibility buffer resolved once per pixel
/// where its sub-samples see one triangle ([`wavetex_geometry::msaa`]); views too large for one
/// buffer are drawn by [`render_texel_values`].
/// `params` as for [`wavetex_geometry::rasterize`] (its back-face culling included: the caller
/// checks its conditions).
pub fn render_texel_values_interactive(
    mesh: &Mesh,
    atlas: &Atlas,
    camera: &Camera,
    texels: &[[f32; 3]],
    params: &RasterParams,
) -> Rendered {
    let n = params.samples_per_axis.max(1);
    if !crate::view::fits_visibility_buffer(camera, n) {
        return render_texel_values(mesh, atlas, camera, texels, n);
    }
    let vis = wavetex_geometry::rasterize_visibility(mesh, camera, params);
    let (rgb, alpha) = vis.texels_to_pixels(atlas, texels);
    Rendered {
        width: camera.width,
        height: camera.height,
        rgb,
        alpha,
    }
}
