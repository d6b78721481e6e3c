//! wavetex-render: images of a Wavelet-Texture model for any camera and light.
//!
//! - [`view`]: [`ModelView`], a decoded model borrowed (mesh, atlas, parameters, captured
//!   conditions, residual), and its renderer ([`ModelView::render`],
//!   [`ModelView::texel_values`]).
//! - [`texels`]: per-texel model shading ([`model_texels`]) and cast shadows ([`lit_mask`]).
//! - [`relight`]: the residual for a condition, blended from the captured ones and transferred
//!   to a moved light ([`add_residual`]).
//! - [`interp`]: which captured views to blend, with what weights ([`residual_weights`]).
//! - [`orbit`]: the turntable of a capture recovered from its cameras ([`Turntable`]): cameras
//!   and lights at an azimuth and elevation about its axis, for sequences and the viewer.
//! - [`raster`]: texel values to an image with sub-pixel coverage ([`render_texel_values`]).
//! - [`surface`]: the generic antialiased surface renderer ([`render_surface`], used by
//!   synthesis): rasterize with sub-pixel coverage, shade each covered sub-sample, average.

pub mod interp;
pub mod orbit;
pub mod raster;
pub mod relight;
pub mod surface;
pub mod texels;
pub mod view;

pub use interp::{residual_weights, Condition, ViewWeights};
pub use orbit::{framing_camera, resize_camera, Turntable};
pub use raster::{render_texel_values, render_texel_values_interactive, Rendered};
pub use relight::{
    add_residual, same_light_geometry, transfer_factors, CapturedShading, ResidualViews,
};
pub use surface::{render_surface, RenderParams, SurfaceHit, SurfaceImage};
pub use texels::{lit_mask, lit_mask_where, model_texels};
pub use view::{ModelParts, ModelView, RenderOptions, RASTER_STRIP_BYTES};
