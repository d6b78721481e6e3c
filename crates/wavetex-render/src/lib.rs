//! wavetex-render: images of a Wavelet-Texture model for any camera and light.
//!
//! - [`surface`]: the generic antialiased surface renderer ([`render_surface`]): rasterize with
//!   sub-pixel coverage, shade each covered sub-sample, average.

pub mod interp;
pub mod surface;

pub use interp::{residual_weights, Condition, ViewWeights};
pub use surface::{render_surface, RenderParams, SurfaceHit, SurfaceImage};
