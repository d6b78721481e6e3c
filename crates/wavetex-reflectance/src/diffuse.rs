//! Diffuse fit: weighted linear least squares of `I_d = K_d * E * cos(theta_i)` per channel,
//! weights = observation weight x `cos(theta_r)` (as in the paper), closed form.

use crate::observe::Obs;
use crate::params::FitParams;

/// Result of a texel's diffuse fit.
#[derive(Debug, Clone, Copy)]
pub(crate) struct DiffuseFit {
    /// `K_d` per channel, clamped to >= 0.
    pub kd: [f64; 3],
    /// Weighted RMS residual over the observations used (mean over channels).
    pub rms: f64,
}

/// `K_d,c = sum(w x d) / sum(w x^2)` with `x = E_c cos(theta_i)`; `None` with fewer than
/// `min_diffuse_obs` observations or a degenerate system.
pub(crate) fn fit_diffuse(obs: &[Obs], p: &FitParams) -> Option<DiffuseFit> {
    let mut sxx = [0.0f64; 3];
    let mut sxd = [0.0f64; 3];
    let mut count = 0usize;
    for o in obs.iter().filter(|o| o.g.cos_r > p.min_cos_r) {
        let w = o.w * o.g.cos_r;
        for c in 0..3 {
            let x = o.e[c] * o.g.cos_i;
            sxx[c] += w * x * x;
            sxd[c] += w * x * o.d[c];
        }
        count += 1;
    }
    if count < p.min_diffuse_obs.max(1) || !sxx.iter().all(|v| *v > 1e-300 && v.is_finite()) {
        return None;
    }
    let kd: [f64; 3] = std::array::from_fn(|c| {
        let k = sxd[c] / sxx[c];
        if k.is_finite() {
            k.max(0.0)
        } else {
            0.0
        }
    });
    let (mut sr, mut sw) = (0.0, 0.0);
    for o in obs.iter().filter(|o| o.g.cos_r > p.min_cos_r) {
        let w = o.w * o.g.cos_r;
        for (c, k) in kd.iter().enumerate() {
            let r = o.d[c] - k * o.e[c] * o.g.cos_i;
            sr += w * r * r;
        }
        sw += 3.0 * w;
    }
    let rms = (sr / sw).sqrt();
    Some(DiffuseFit {
        kd,
        rms: if rms.is_finite() { rms } else { 0.0 },
    })
}
