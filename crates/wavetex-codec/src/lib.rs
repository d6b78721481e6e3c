//! wavetex-codec: the bit-level half of the `.wtex` format.
//!
//! Main types and data flow:
//!
//! - [`rc`]: an adaptive binary range coder ([`rc::Encoder`], [`rc::Decoder`], [`rc::Context`]) and
//!   an adaptive Exp-Golomb binarisation ([`rc::ExpGolomb`]).
//! - [`quant::Quantizer`]: dead-zone scalar quantisation `f32 -> i32` and back.
//! - [`coeff::CoeffCoder`]: codes many equal-shaped blocks of quantised wavelet coefficients (one
//!   block per patch) with significance / sign / magnitude contexts driven by a band map.
//! - [`tree::TreeCoder`]: codes a matrix of quantised coefficients whose rows and columns each form a
//!   tree (RAHT surface coefficients x view-axis wavelet coefficients), contexts from both parents.
//! - [`image`]: lossy coding of multi-channel `f32` block images (parameter maps): 2-D DWT,
//!   quantisation, [`coeff::CoeffCoder`].
//! - [`mesh`]: [`mesh::encode_mesh`] / [`mesh::decode_mesh`]: a traversal connectivity coder
//!   (Edgebreaker class, any topology) and multi-parallelogram-predicted quantised positions, all
//!   range-coded; vertices and triangles are reordered, and the encoder returns the decoded mesh
//!   with the maps back to the input.
//! - [`limits::Limits`]: the caller's memory budget for one decode, on top of the bounds the input
//!   length sets.
//! - [`container::Container`]: the `.wtex` file: magic, version, a CRC-32-protected section table
//!   and sections, the first being JSON metadata; atomic writes.
//!
//! The pipeline quantises transform coefficients with a [`quant::Quantizer`], codes them with a
//! [`coeff::CoeffCoder`] into section payloads, and stores those in a [`container::Container`].
//! Every decoder here treats its input as untrusted: it never panics, and it allocates only what the
//! input length justifies. Errors are [`CodecError`]. The byte layouts are in `docs/FORMAT.md`.

pub mod atomic;
pub mod bytes;
pub mod coeff;
pub mod container;
mod error;
pub mod image;
pub mod limits;
pub mod mesh;
pub mod quant;
pub mod rc;
pub mod tree;

pub use error::{CodecError, Result};
pub use limits::Limits;
