//! wavetex-wavelet: filter banks, single-level 1-D and multilevel N-D discrete wavelet
//! transforms, and coefficient selection. No domain types.
//!
//! Main types and data flow:
//! - [`Wavelet`] (a filter bank from a PyWavelets name, coefficients in the generated
//!   `filters.rs`, copied from PyWavelets' published tables) and [`Mode`] (signal extension);
//!   [`max_levels`] (PyWavelets' `dwt_max_level`), [`max_dyadic_levels`] (fast-path limit).
//! - Single level 1-D: [`dwt`], [`idwt`], [`dwt_len`] — same lengths and values as PyWavelets
//!   and MATLAB, every mode, odd lengths included.
//! - General multilevel N-D (reference semantics, any mode and length): [`wavedecn`] ->
//!   [`Coeffs`] -> [`waverecn`], on [`NdArray`]s of `f64`.
//! - The codec's fast path: [`Plan`] (shape + levels per axis, periodization only, lengths
//!   divisible by `2^levels`) transforms a contiguous row-major block in place into Mallat layout
//!   ([`Plan::forward`], [`Plan::inverse`] with a reusable [`Scratch`]), or a whole batch of
//!   equal-shaped blocks in parallel ([`Plan::forward_batch`]); [`Plan::band_map`] labels each
//!   coefficient with its sub-band. Generic over [`Float`] (`f32`, `f64`).
//! - Surfaces: [`Raht`] (the region-adaptive hierarchical transform over weighted 3-D points,
//!   coarse-to-fine coefficients with parents and scales for context modelling).
//! - Selection ([`select`]): [`keep_count`], [`select_largest`] (O(n) quickselect,
//!   deterministic ties) and batch variants, [`keep_by_threshold`], [`zero_all_but`].

mod contig;
mod dwt1d;
mod error;
mod filters;
mod float;
mod kernel;
mod nd;
mod plan;
pub mod raht;
pub mod select;
mod wavelet;

/// The wavelet names [`Wavelet::from_name`] accepts, as the error and the command-line help
/// list them.
pub const WAVELET_NAMES: &str = "haar, db1..db38, sym2..sym20, coif1..coif17, bior1.1..bior6.8 \
     and rbio1.1..rbio6.8 (the PyWavelets set: bior/rbio 1.1, 1.3, 1.5, 2.2, 2.4, 2.6, 2.8, 3.1, \
     3.3, 3.5, 3.7, 3.9, 4.4, 5.5, 6.8)";

pub use dwt1d::{dwt, dwt_len, idwt, idwt_len};
pub use error::WaveletError;
pub use float::Float;
pub use nd::{wavedecn, waverecn, Coeffs, DetailLevel, Levels, NdArray};
pub use plan::{Plan, Scratch};
pub use raht::{Raht, RahtMask, RahtParams};
pub use select::{
    keep_by_threshold, keep_count, select_largest, select_largest_per_block, select_largest_pooled,
    zero_all_but, Selection,
};
pub use wavelet::{max_dyadic_levels, max_levels, Mode, Wavelet};
