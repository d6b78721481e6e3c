//! wavetex-capture: reads a `wavetex-capture/1` turntable capture, separates diffuse and specular
//! reflection (circular polarizers), and unwraps every view onto the geometry crate's
//! triangle-patch atlas.
//!
//! Data flow:
//!
//! 1. [`spec`]: `capture.json` (or `heldout.json`) is parsed and validated into a
//!    [`spec::CaptureSpec`] / [`spec::ViewSpec`]s; every error names the file and JSON path
//!    ([`CaptureError`]).
//! 2. [`Capture::open`] (or [`Capture::open_with`] and its [`ReadParams`]: confinement to the
//!    capture folder, size caps, [`source`]) loads the mesh, decodes all images in parallel to linear [`ImageRgb`]
//!    with per-pixel validity ([`image`]), checks sizes against cameras and computes the gain
//!    ([`separate::white_gain`]); [`checks`] then refuses what the build would refuse and lists
//!    [`Warning`]s.
//! 3. [`unwrap::unwrap`] builds the atlas and, per view, solves texel values (least squares through
//!    the sample matrix, [`solve`]) for the diffuse (`gain * filtered`) and unfiltered images; the
//!    result [`Unwrapped`] holds view-major [`TexelViews`] `[view][texel][rgb]` and weights.
//! 4. [`mask`] finds each view's object pixels; [`roundtrip`] renders the unwrapped atlas back and measures the RMSE; [`summary`] and
//!    [`dump`] serve `wavetex capture check`.
//! 5. [`import`] turns the camera poses of COLMAP or nerfstudio into a `capture.json`.

// Per-channel loops over `[f32; 3]` read more clearly with an index.
#![allow(clippy::needless_range_loop)]

pub mod capture;
pub mod checks;
pub mod dump;
pub mod error;
pub mod image;
pub mod import;
pub mod mask;
pub mod operators;
pub mod roundtrip;
pub mod separate;
pub mod solve;
pub mod source;
pub mod spec;
pub mod summary;
pub mod unwrap;

pub use capture::{Capture, View};
pub use checks::Warning;
pub use error::{human_bytes, CaptureError};
pub use image::ImageRgb;
pub use operators::{ViewOperator, ViewOperators};
pub use source::ReadParams;
pub use unwrap::{unwrap, Silhouette, UnwrapMethod, UnwrapParams, Unwrapped};
pub use wavetex_geometry::TexelViews;
