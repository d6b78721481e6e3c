//! General multilevel N-D transform with PyWavelets `wavedecn`/`waverecn` semantics (any mode,
//! any lengths), plus per-axis level counts.

use crate::dwt1d::{dwt, idwt};
use crate::error::WaveletError;
use crate::wavelet::{Mode, Wavelet};

/// A dense row-major (C order) N-D array of `f64`.
#[derive(Debug, Clone, PartialEq)]
pub struct NdArray {
    /// Extent of each axis.
    pub shape: Vec<usize>,
    /// Values in C order; `data.len() == shape.iter().product()`.
    pub data: Vec<f64>,
}

impl NdArray {
    /// Wrap `data` with `shape`, checking the element count.
    pub fn new(shape: Vec<usize>, data: Vec<f64>) -> Result<NdArray, WaveletError> {
        let n = checked_len(&shape)?;
        if n != data.len() {
            return Err(WaveletError::InvalidInput(format!(
                "shape {shape:?} holds {n} elements but {} were given",
                data.len()
            )));
        }
        Ok(NdArray { shape, data })
    }
}

fn checked_len(shape: &[usize]) -> Result<usize, WaveletError> {
    shape.iter().try_fold(1usize, |a, &b| {
        a.checked_mul(b)
            .ok_or_else(|| WaveletError::Limit(format!("shape {shape:?} overflows usize")))
    })
}

/// Level count of a multilevel transform.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Levels {
    /// The same count on every transformed axis (PyWavelets' `level`).
    Uniform(usize),
    /// One count per entry of `axes` (0 leaves that axis untouched).
    PerAxis(Vec<usize>),
}

impl From<usize> for Levels {
    fn from(v: usize) -> Self {
        Levels::Uniform(v)
    }
}

/// The detail bands produced by one decomposition level.
#[derive(Debug, Clone, PartialEq)]
pub struct DetailLevel {
    /// Axes transformed at this level, in order; key letters follow this order.
    pub axes: Vec<usize>,
    /// `(key, band)`: one letter per entry of `axes`, `a` low-pass, `d` high-pass, in
    /// PyWavelets order (`aad`, `ada`, `add`, `daa`, ...); the all-`a` band is not stored.
    pub bands: Vec<(String, NdArray)>,
    /// Shape of the approximation this level decomposed (what its inverse reconstructs).
    pub input_shape: Vec<usize>,
}

/// Result of [`wavedecn`]: coarsest approximation and the detail levels, coarsest first
/// (PyWavelets' `[cA_n, {details_n}, ..., {details_1}]`).
#[derive(Debug, Clone, PartialEq)]
pub struct Coeffs {
    /// The all-low-pass band of the deepest level.
    pub approx: NdArray,
    /// Detail levels, `details[0]` the coarsest.
    pub details: Vec<DetailLevel>,
    /// Wavelet used.
    pub wavelet: Wavelet,
    /// Mode used.
    pub mode: Mode,
}

fn strides_of(shape: &[usize], axis: usize) -> (usize, usize, usize) {
    let outer: usize = shape[..axis].iter().product();
    let n = shape[axis];
    let inner: usize = shape[axis + 1..].iter().product();
    (outer, n, inner)
}

fn dwt_axis(a: &NdArray, axis: usize, w: &Wavelet, mode: Mode) -> (NdArray, NdArray) {
    let (outer, n, inner) = strides_of(&a.shape, axis);
    let len = crate::dwt_len(n, w.filter_len(), mode);
    let mut shape = a.shape.clone();
    shape[axis] = len;
    let total = outer * len * inner;
    let mut lo = vec![0.0; total];
    let mut hi = vec![0.0; total];
    let mut line = vec![0.0; n];
    for o in 0..outer {
        for i in 0..inner {
            for (r, v) in line.iter_mut().enumerate() {
                *v = a.data[(o * n + r) * inner + i];
            }
            let (ca, cd) = dwt(&line, w, mode);
            for r in 0..len {
                lo[(o * len + r) * inner + i] = ca[r];
                hi[(o * len + r) * inner + i] = cd[r];
            }
        }
    }
    (
        NdArray {
            shape: shape.clone(),
            data: lo,
        },
        NdArray { shape, data: hi },
    )
}

fn idwt_axis(
    lo: &NdArray,
    hi: &NdArray,
    axis: usize,
    out_len: usize,
    w: &Wavelet,
    mode: Mode,
) -> Result<NdArray, WaveletError> {
    if lo.shape != hi.shape {
        return Err(WaveletError::InvalidInput(format!(
            "bands of shapes {:?} and {:?} cannot be combined",
            lo.shape, hi.shape
        )));
    }
    let (outer, len, inner) = strides_of(&lo.shape, axis);
    let mut shape = lo.shape.clone();
    shape[axis] = out_len;
    let mut out = vec![0.0; outer * out_len * inner];
    let mut ca = vec![0.0; len];
    let mut cd = vec![0.0; len];
    for o in 0..outer {
        for i in 0..inner {
            for r in 0..len {
                ca[r] = lo.data[(o * len + r) * inner + i];
                cd[r] = hi.data[(o * len + r) * inner + i];
            }
            let x = idwt(&ca, &cd, w, mode, out_len)?;
            for (r, v) in x.iter().enumerate() {
                out[(o * out_len + r) * inner + i] = *v;
            }
        }
    }
    Ok(NdArray { shape, data: out })
}

/// Multilevel N-D forward transform like PyWavelets `wavedecn(data, wavelet, mode, level, axes)`.
///
/// `axes` (default: all, in order) are transformed; with [`Levels::PerAxis`] an axis takes part
/// in levels `1..=its count`. Each level transforms only the previous all-low-pass band.
pub fn wavedecn(
    data: &[f64],
    shape: &[usize],
    wavelet: &Wavelet,
    mode: Mode,
    levels: Levels,
    axes: Option<&[usize]>,
) -> Result<Coeffs, WaveletError> {
    let all: Vec<usize> = (0..shape.len()).collect();
    let axes = axes.unwrap_or(&all);
    for (i, &a) in axes.iter().enumerate() {
        if a >= shape.len() || axes[..i].contains(&a) {
            return Err(WaveletError::InvalidInput(format!(
                "axes {axes:?} invalid for {} dimensions",
                shape.len()
            )));
        }
    }
    let lv: Vec<usize> = match levels {
        Levels::Uniform(l) => vec![l; axes.len()],
        Levels::PerAxis(v) => {
            if v.len() != axes.len() {
                return Err(WaveletError::InvalidInput(format!(
                    "{} level counts for {} axes",
                    v.len(),
                    axes.len()
                )));
            }
            v
        }
    };
    for &a in axes {
        if shape[a] == 0 {
            return Err(WaveletError::InvalidInput(format!("axis {a} has length 0")));
        }
    }
    let mut cur = NdArray::new(shape.to_vec(), data.to_vec())?;
    let max_l = lv.iter().copied().max().unwrap_or(0);
    let mut details = Vec::with_capacity(max_l);
    for l in 1..=max_l {
        let act: Vec<usize> = axes
            .iter()
            .zip(&lv)
            .filter(|(_, &c)| c >= l)
            .map(|(&a, _)| a)
            .collect();
        let input_shape = cur.shape.clone();
        let mut bands: Vec<(String, NdArray)> = vec![(String::new(), cur)];
        for &a in &act {
            let mut next = Vec::with_capacity(bands.len() * 2);
            for (key, arr) in bands {
                let (lo, hi) = dwt_axis(&arr, a, wavelet, mode);
                next.push((format!("{key}a"), lo));
                next.push((format!("{key}d"), hi));
            }
            bands = next;
        }
        let mut it = bands.into_iter();
        // bands[0] is the all-`a` key (binary order, `a` = 0).
        let (_, approx) = it
            .next()
            .ok_or_else(|| WaveletError::InvalidInput("no band produced".into()))?;
        cur = approx;
        details.push(DetailLevel {
            axes: act,
            bands: it.collect(),
            input_shape,
        });
    }
    details.reverse();
    Ok(Coeffs {
        approx: cur,
        details,
        wavelet: *wavelet,
        mode,
    })
}

/// Multilevel N-D inverse of [`wavedecn`]: returns the array with the original shape.
pub fn waverecn(c: &Coeffs) -> Result<NdArray, WaveletError> {
    let mut cur = c.approx.clone();
    for lev in &c.details {
        let k = lev.axes.len();
        if lev.bands.len() + 1 != 1 << k {
            return Err(WaveletError::InvalidInput(format!(
                "level on axes {:?} has {} detail bands, expected {}",
                lev.axes,
                lev.bands.len(),
                (1usize << k) - 1
            )));
        }
        // Index bands by their binary key (first axis = most significant bit, `d` = 1).
        let mut slots: Vec<Option<NdArray>> = vec![None; 1 << k];
        slots[0] = Some(cur);
        for (key, arr) in &lev.bands {
            if key.len() != k || !key.bytes().all(|b| b == b'a' || b == b'd') {
                return Err(WaveletError::InvalidInput(format!("bad band key `{key}`")));
            }
            let idx = key
                .bytes()
                .fold(0usize, |acc, b| (acc << 1) | usize::from(b == b'd'));
            slots[idx] = Some(arr.clone());
        }
        let mut bands: Vec<NdArray> = slots
            .into_iter()
            .map(|s| s.ok_or_else(|| WaveletError::InvalidInput("missing detail band".into())))
            .collect::<Result<_, _>>()?;
        for &a in lev.axes.iter().rev() {
            let target = *lev.input_shape.get(a).ok_or_else(|| {
                WaveletError::InvalidInput(format!("axis {a} outside input shape"))
            })?;
            let mut next = Vec::with_capacity(bands.len() / 2);
            for pair in bands.chunks_exact(2) {
                next.push(idwt_axis(
                    &pair[0], &pair[1], a, target, &c.wavelet, c.mode,
                )?);
            }
            bands = next;
        }
        cur = bands
            .pop()
            .ok_or_else(|| WaveletError::InvalidInput("no band left".into()))?;
    }
    Ok(cur)
}
