//! wavetex: the Wavelet-Texture pipeline facade.
//!
//! - [`build`](build::build): a [`Capture`](wavetex_capture::Capture) in, the bytes of a `.wtex`
//!   model out ([`BuildParams`], [`Built`], [`BuildReport`]).
//! - [`chunked`]: the same build as stages for separate processes (a cluster's job array), in a
//!   work folder, resumable.
//! - [`Model`]: a decoded model; [`Model::render`] draws it for any camera and light.
//! - [`eval`]: builds at several keep ratios and measures bytes against image error, writing the
//!   report of [`report`].
//! - `synth` (feature `synth`): synthetic captures with known ground truth; `demo` (features
//!   `report` and `synth`): the whole method on one.
//!
//! Cargo features (off by default for a library user; `wavetex-cli` turns them on): `report`
//! (the plot, figure and HTML writers of [`report`] and [`eval::eval`]: plotters and an
//! embedded font) and `synth` (synthetic captures and the demo).
//!
//! Sections of the file: [`sections`] (mesh, atlas, conditions, parameters) and [`residual`]
//! (the wavelet-coded residual); [`table1`] the codecs the paper's Table 1 compares with it.

pub mod backproject;
pub mod build;
pub mod chunked;
#[cfg(all(feature = "report", feature = "synth"))]
pub mod demo;
pub mod display;
mod error;
pub mod eval;
pub mod export;
pub mod fitdump;
pub mod io;
pub mod memory;
pub mod model;
pub mod normalmap;
pub mod ondemand;
pub mod polarization;
pub mod progress;
pub mod rate;
pub mod refine;
pub mod report;
pub mod residual;
pub mod sections;
pub mod separation;
pub mod sepreport;
pub mod sequence;
pub mod specstep;
pub mod surface;
#[cfg(feature = "synth")]
pub mod synth;
pub mod table1;

pub use build::{
    build, build_file, BuildParams, BuildReport, Built, BuiltFile, ViewOperatorCounts,
};
pub use display::ResidualDomain;
pub use error::Error;
pub use model::{
    DecodeParams, Layout, Meta, Model, RenderOptions, Rendered, ResidualDecode, ResidualMode,
};
pub use normalmap::{AutoChoice, BakeParams, NormalSource};
pub use progress::{NoProgress, Progress};
pub use refine::{MeshRefine, RefineChoice};
pub use separation::{Separation, SeparationParams};
pub use wavetex_codec::Limits;
pub use wavetex_reflectance::{MaterialsReport, NormalParams, SpecularModel, SpecularSharing};
