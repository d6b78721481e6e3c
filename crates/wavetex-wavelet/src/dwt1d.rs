//! Single-level 1-D DWT/IDWT with PyWavelets/MATLAB semantics for every [`Mode`].

use crate::error::WaveletError;
use crate::kernel::{self, FwdTaps, InvTaps, Lines, Run};
use crate::wavelet::{Mode, Wavelet};

/// Number of coefficients per band of a single-level DWT of `n` samples (PyWavelets'
/// `dwt_coeff_len`): `ceil(n/2)` for periodization, `floor((n + filter_len - 1)/2)` otherwise.
pub fn dwt_len(n: usize, filter_len: usize, mode: Mode) -> usize {
    if n == 0 {
        return 0;
    }
    match mode {
        Mode::Periodization => n.div_ceil(2),
        _ => (n + filter_len - 1) / 2,
    }
}

/// Length of the full reconstruction from `coeff_len` coefficients per band (PyWavelets'
/// `idwt` output length): `2 * coeff_len` for periodization, `2 * coeff_len - filter_len + 2`
/// otherwise (0 when that is not positive).
pub fn idwt_len(coeff_len: usize, filter_len: usize, mode: Mode) -> usize {
    match mode {
        Mode::Periodization => 2 * coeff_len,
        _ => (2 * coeff_len + 2).saturating_sub(filter_len),
    }
}

/// Extended sample `x[i]` for index `i` (possibly outside `[0, n)`) under `mode`.
fn extended(x: &[f64], i: isize, mode: Mode) -> f64 {
    let n = x.len() as isize;
    if (0..n).contains(&i) {
        return x[i as usize];
    }
    match mode {
        Mode::Zero => 0.0,
        Mode::Periodic | Mode::Periodization => x[i.rem_euclid(n) as usize],
        Mode::Symmetric => {
            let m = i.rem_euclid(2 * n);
            let j = if m < n { m } else { 2 * n - 1 - m };
            x[j as usize]
        }
    }
}

/// Single-level forward DWT of `x`: returns `(approximation, detail)`, each of length
/// [`dwt_len`]. An empty input gives empty outputs.
pub fn dwt(x: &[f64], w: &Wavelet, mode: Mode) -> (Vec<f64>, Vec<f64>) {
    let n = x.len();
    let f = w.filter_len();
    let len = dwt_len(n, f, mode);
    if n == 0 {
        return (Vec::new(), Vec::new());
    }
    if mode == Mode::Periodization {
        // Odd lengths: pad by repeating the last sample (PyWavelets, MATLAB 'per').
        let mut buf: Vec<f64> = x.to_vec();
        if n % 2 == 1 {
            buf.push(x[n - 1]);
        }
        let m = buf.len();
        let taps = FwdTaps::<f64>::new(w.dec_lo(), w.dec_hi());
        let mut scratch = vec![0.0; kernel::fwd_scratch_len(m, f, 1)];
        let runs = [Run { base: 0, len: 1 }];
        kernel::forward_tile::<f64, 1>(&mut buf, Lines::Runs(&runs), 1, m, 1, &taps, &mut scratch);
        let hi = buf.split_off(m / 2);
        return (buf, hi);
    }
    // o[k] = sum_j filt[j] * xe(2k + 1 - j), k in 0..len.
    let (dlo, dhi) = (w.dec_lo(), w.dec_hi());
    let mut ca = vec![0.0; len];
    let mut cd = vec![0.0; len];
    for k in 0..len {
        let (mut a, mut d) = (0.0, 0.0);
        for j in 0..f {
            let v = extended(x, 2 * k as isize + 1 - j as isize, mode);
            a += dlo[j] * v;
            d += dhi[j] * v;
        }
        ca[k] = a;
        cd[k] = d;
    }
    (ca, cd)
}

/// Single-level inverse DWT: reconstructs `out_len` samples from `ca` and `cd` (equal lengths).
/// `out_len` may be at most [`idwt_len`] (use one less to undo an odd-length decomposition).
pub fn idwt(
    ca: &[f64],
    cd: &[f64],
    w: &Wavelet,
    mode: Mode,
    out_len: usize,
) -> Result<Vec<f64>, WaveletError> {
    if ca.len() != cd.len() {
        return Err(WaveletError::InvalidInput(format!(
            "idwt: approximation has {} coefficients, detail {}",
            ca.len(),
            cd.len()
        )));
    }
    let f = w.filter_len();
    let full = idwt_len(ca.len(), f, mode);
    if out_len > full {
        return Err(WaveletError::InvalidInput(format!(
            "idwt: out_len {out_len} exceeds the {full} samples {} coefficients give",
            ca.len()
        )));
    }
    let l = ca.len();
    if l == 0 {
        return Ok(Vec::new());
    }
    let mut out = match mode {
        Mode::Periodization => {
            let mut buf = Vec::with_capacity(2 * l);
            buf.extend_from_slice(ca);
            buf.extend_from_slice(cd);
            let taps = InvTaps::<f64>::new(w.rec_lo(), w.rec_hi());
            let mut scratch = vec![0.0; kernel::inv_scratch_len(2 * l, f, 1)];
            let runs = [Run { base: 0, len: 1 }];
            kernel::inverse_tile::<f64, 1>(
                &mut buf,
                Lines::Runs(&runs),
                1,
                2 * l,
                1,
                &taps,
                &mut scratch,
            );
            buf
        }
        _ => {
            // out[t] = sum_j rec[j] * u[t + F - 2 - j], u the zero-upsampled coefficients
            // (u[2k] = c[k]): PyWavelets' `upsampling_convolution_valid_sf`.
            let (rlo, rhi) = (w.rec_lo(), w.rec_hi());
            let mut out = vec![0.0; full];
            for (t, o) in out.iter_mut().enumerate() {
                let mut s = 0.0;
                for j in 0..f {
                    let u = t as isize + f as isize - 2 - j as isize;
                    if u < 0 || u % 2 != 0 {
                        continue;
                    }
                    let k = (u / 2) as usize;
                    if k < l {
                        s += rlo[j] * ca[k] + rhi[j] * cd[k];
                    }
                }
                *o = s;
            }
            out
        }
    };
    out.truncate(out_len);
    Ok(out)
}
