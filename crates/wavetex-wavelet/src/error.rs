//! Error type of the crate.

/// Everything that can go wrong in `wavetex-wavelet`, classified by cause.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WaveletError {
    /// The wavelet name is not one of the supported filter banks (unsupported input).
    #[error("unsupported wavelet `{0}` (expected {names})", names = crate::WAVELET_NAMES)]
    UnknownWavelet(String),
    /// An argument is inconsistent (shape/length mismatch, bad axis, ...).
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// The fast path needs every transformed axis divisible by `2^levels`.
    #[error(
        "axis {axis} of length {len} is not divisible by 2^{levels} (at most {max} levels fit)"
    )]
    NotDivisible {
        /// Axis index.
        axis: usize,
        /// Axis length.
        len: usize,
        /// Requested level count.
        levels: usize,
        /// Largest level count that fits (`max_dyadic_levels(len)`).
        max: usize,
    },
    /// A size limit was exceeded (element count overflow, too many bands for a `u8` id).
    #[error("limit exceeded: {0}")]
    Limit(String),
}
