//! Filter banks ([`Wavelet`]) and signal extension modes ([`Mode`]).

use crate::error::WaveletError;
use crate::filters::{RawFilter, FILTERS};

/// Signal extension mode of the single-level transform (PyWavelets / MATLAB semantics).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    /// Non-expansive periodic transform: `ceil(n/2)` coefficients per band (an odd signal is first
    /// padded by repeating its last sample). The codec's default.
    Periodization,
    /// Half-sample symmetric extension (`x[-1] = x[0]`), expansive.
    Symmetric,
    /// Periodic extension (`x[-1] = x[n-1]`), expansive.
    Periodic,
    /// Zero padding, expansive.
    Zero,
}

impl Mode {
    /// Parse a PyWavelets mode name (`periodization`, `symmetric`, `periodic`, `zero`).
    pub fn from_name(name: &str) -> Result<Mode, WaveletError> {
        match name {
            "periodization" | "per" => Ok(Mode::Periodization),
            "symmetric" | "sym" => Ok(Mode::Symmetric),
            "periodic" | "ppd" => Ok(Mode::Periodic),
            "zero" | "zpd" => Ok(Mode::Zero),
            other => Err(WaveletError::InvalidInput(format!(
                "unknown mode `{other}`"
            ))),
        }
    }
}

/// A two-channel filter bank: decomposition and reconstruction low/high-pass filters, all of the
/// same (even) length, in PyWavelets' convention.
#[derive(Debug, Clone, Copy)]
pub struct Wavelet {
    raw: &'static RawFilter,
}

impl Wavelet {
    /// Look up a filter bank by its PyWavelets name: `haar`, `db1`..`db38`, `sym2`..`sym20`,
    /// `coif1`..`coif17`, `bior1.1`..`bior6.8`, `rbio1.1`..`rbio6.8`.
    pub fn from_name(name: &str) -> Result<Wavelet, WaveletError> {
        FILTERS
            .iter()
            .find(|f| f.name == name)
            .map(|raw| Wavelet { raw })
            .ok_or_else(|| WaveletError::UnknownWavelet(name.to_string()))
    }

    /// Names of every available filter bank.
    pub fn names() -> impl Iterator<Item = &'static str> {
        FILTERS.iter().map(|f| f.name)
    }

    /// The PyWavelets name.
    pub fn name(&self) -> &'static str {
        self.raw.name
    }

    /// Filter length (the same for all four filters).
    pub fn filter_len(&self) -> usize {
        self.raw.dec_lo.len()
    }

    /// Whether the bank is orthogonal (then the periodized transform preserves energy).
    pub fn is_orthogonal(&self) -> bool {
        self.raw.orthogonal
    }

    /// Decomposition low-pass filter.
    pub fn dec_lo(&self) -> &'static [f64] {
        self.raw.dec_lo
    }

    /// Decomposition high-pass filter.
    pub fn dec_hi(&self) -> &'static [f64] {
        self.raw.dec_hi
    }

    /// Reconstruction low-pass filter.
    pub fn rec_lo(&self) -> &'static [f64] {
        self.raw.rec_lo
    }

    /// Reconstruction high-pass filter.
    pub fn rec_hi(&self) -> &'static [f64] {
        self.raw.rec_hi
    }

    /// Perfect-reconstruction defect of the tabulated coefficients: the largest deviation of
    /// `sum_j rec[j] dec[F-1-j+2m]` from `delta(m)` (same channel) or 0 (cross channel), over all
    /// shifts `m`. About 1e-16 for db/coif/haar; the published sym/bior tables carry fewer digits
    /// (up to ~1.4e-11 for sym20), which bounds how exactly any implementation using them can
    /// reconstruct.
    pub fn pr_defect(&self) -> f64 {
        let f = self.filter_len() as isize;
        let pairs: [(&[f64], &[f64], f64); 4] = [
            (self.rec_lo(), self.dec_lo(), 1.0),
            (self.rec_hi(), self.dec_hi(), 1.0),
            (self.rec_lo(), self.dec_hi(), 0.0),
            (self.rec_hi(), self.dec_lo(), 0.0),
        ];
        let mut worst = 0.0f64;
        for (r, d, diag) in pairs {
            for m in -f..f {
                let mut s = 0.0;
                for j in 0..f {
                    let k = f - 1 - j + 2 * m;
                    if (0..f).contains(&k) {
                        s += r[j as usize] * d[k as usize];
                    }
                }
                let target = if m == 0 { diag } else { 0.0 };
                worst = worst.max((s - target).abs());
            }
        }
        worst
    }
}

impl PartialEq for Wavelet {
    fn eq(&self, other: &Self) -> bool {
        self.raw.name == other.raw.name
    }
}

/// PyWavelets' `dwt_max_level`: the deepest useful decomposition of a length-`n` signal with a
/// filter of length `filter_len` (`floor(log2(n / (filter_len - 1)))`, 0 when `n < filter_len - 1`).
pub fn max_levels(n: usize, filter_len: usize) -> usize {
    if filter_len < 2 {
        return 0;
    }
    let f = filter_len - 1;
    if n < f {
        return 0;
    }
    let ratio = n / f;
    (usize::BITS - 1 - ratio.leading_zeros()) as usize
}

/// The largest level count the in-place fast path ([`crate::Plan`]) accepts for an axis of length
/// `n`: the number of times `n` can be halved exactly (trailing zero bits; 0 for `n == 0`).
pub fn max_dyadic_levels(n: usize) -> usize {
    if n == 0 {
        0
    } else {
        n.trailing_zeros() as usize
    }
}
