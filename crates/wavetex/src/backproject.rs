//! Multi-view super-resolution of the diffuse observations: iterative back-projection (after
//! Irani and Peleg's) with a per-texel significance gate.
//!
//! The unwrapping ([`wavetex_capture::unwrap()`]) solves each view alone, pulled toward the
//! plain bilinear samples of that view. A texture finer than one view's pixels then comes out
//! of every view smoothed and aliased its own way, and the fit's `K_d` (a weighted mean over
//! the views) is blurred by all of them: the residual has to restore the detail view by view,
//! and a novel view, blending two views' residuals, gets neither view's detail right.
//!
//! One round ([`back_project_round`]), for the model fitted so far:
//!
//! 1. every view's diffuse image is re-solved toward the model's diffuse values
//!    ([`wavetex_capture::unwrap::solve_diffuse_with_prior`]): `x_v = m_v + c_v`, where `c_v`
//!    is the least-energy correction that makes the model reproduce that view;
//! 2. per texel, the corrections of the views that observe it are regressed on the model's
//!    values (channel means): `c_v ~ r m_v`, a relative correction `r` with variance
//!    `var(r) = s^2 / sum m_v^2` (`s^2` the spread of `c_v - r m_v`). The share kept is the
//!    positive-part James-Stein gain `g = max(0, 1 - var(r) / r^2)`: detail that every view
//!    agrees on passes, sensor noise and view-dependent effects the model does not hold
//!    (shading a coarse mesh gets wrong, which differs from view to view) mostly do not (pure
//!    noise over 18 views keeps 0.16 on average). The Wiener form `r^2 / (r^2 + var(r))`
//!    measured the same on the clean captures and worse on the noisy one (noisy-192-45-8bit at
//!    keep 1: 49,795 B at 5.042 against 48,220 B at 5.037);
//! 3. each observation moves toward its re-solved value by the texel's gain, `o_v + g (x_v -
//!    o_v)`: gain 0 keeps the observation as it was (moving it toward the model's value instead
//!    measured worse where the normals change after this stage, as the highlight refinement
//!    changes them: bumpy-128-36-mf600 at keep 1 5.68 against 5.58), and the caller refits.
//!
//! Only the diffuse observations move: the specular ones stay as unwrapped (gating them toward
//! the model's own lobe measured worse: bumpy-128-36-mf600 at keep 1 6.00 against 5.63).
//! Figures: docs/RESULTS.md, "Diffuse observations sharpened across the views".

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use wavetex_capture::unwrap::{solve_diffuse_with_prior, UnwrapParams};
use wavetex_capture::{Capture, ViewOperators};
use wavetex_geometry::{Atlas, Mesh};
use wavetex_reflectance::Parameters;
use wavetex_render::relight::luma;
use wavetex_render::{model_texels, Condition};

use crate::residual::TexelViews;
use crate::Error;

/// Rounds of back-projection a build runs by default in the surface layout (docs/RESULTS.md:
/// a third round, measured with the Wiener gate, gained 0.01-0.02 RMSE for 0.3-1.7% more bytes
/// and a third more time).
pub const DEFAULT_ROUNDS: usize = 2;

/// Fewest observing views whose corrections a texel's gain is measured from; texels seen by
/// fewer take gain 0 (their observations become the model's values, so the refit keeps theirs).
pub const MIN_VIEWS: usize = 3;

/// What one round reads besides the observations and the model.
#[derive(Clone, Copy)]
pub struct BackProjectInput<'a> {
    /// The capture.
    pub capture: &'a Capture,
    /// The mesh as the decoder sees it.
    pub mesh: &'a Mesh,
    /// The atlas.
    pub atlas: &'a Atlas,
    /// Per view its condition.
    pub conds: &'a [Condition],
    /// Cast-shadow test per texel-view `[view * n_texels + texel]`.
    pub lit: &'a [bool],
    /// Weight per texel-view (0: unobserved; those observations are left as they are).
    pub weight: &'a [f32],
    /// The unwrapping's solver settings.
    pub unwrap: &'a UnwrapParams,
    /// The views' operators kept so far.
    pub operators: &'a ViewOperators,
}

/// Figures of the back-projection, as the build report gives them.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct BackProjectReport {
    /// Rounds run.
    pub rounds: usize,
    /// Mean gain over the texels with a measured gain, per round.
    pub mean_gain: Vec<f64>,
    /// Share of the texels with a gain above one half, per round.
    pub passed: Vec<f64>,
    /// Why no round ran, where none did although some were asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub skipped: Option<String>,
}

/// Figures of one round.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoundStats {
    /// Mean gain over the texels with a measured gain.
    pub mean_gain: f64,
    /// Share of the texels with a gain above one half.
    pub passed: f64,
}

/// The positive-part James-Stein gain of one texel from `(model, correction)` channel means
/// over its observing views (module doc, step 2); `None` with fewer than [`MIN_VIEWS`] views or no model signal.
pub fn texel_gain(samples: impl Iterator<Item = (f32, f32)> + Clone) -> Option<f32> {
    let (mut smm, mut smc, mut n) = (0.0f64, 0.0f64, 0usize);
    for (m, c) in samples.clone() {
        let (m, c) = (f64::from(m), f64::from(c));
        smm += m * m;
        smc += m * c;
        n += 1;
    }
    if n < MIN_VIEWS || smm <= 0.0 {
        return None;
    }
    let r = smc / smm;
    let spread: f64 = samples
        .map(|(m, c)| {
            let e = f64::from(c) - r * f64::from(m);
            e * e
        })
        .sum::<f64>()
        / (n - 1) as f64;
    let var = spread / smm;
    // Positive-part James-Stein: the share of `r^2` above what the noise alone gives.
    let g = if r * r > 0.0 {
        (1.0 - var / (r * r)).max(0.0)
    } else {
        0.0
    };
    Some(g as f32)
}

/// One round of back-projection of `diffuse` (one row per view) toward `fitted` (module doc).
/// Deterministic for any thread count: each view's solve depends on its own inputs, and each
/// texel's gain is summed over the views in order.
pub fn back_project_round(
    input: &BackProjectInput<'_>,
    fitted: &Parameters,
    diffuse: &mut TexelViews,
) -> Result<RoundStats, Error> {
    let nt = input.atlas.texel_count;
    let nv = input.conds.len();
    if nt == 0 || nv == 0 {
        return Ok(RoundStats {
            mean_gain: 0.0,
            passed: 0.0,
        });
    }
    let observed = |v: usize, t: usize| input.weight[v * nt + t] > 0.0;
    let model = |v: usize| {
        model_texels(
            input.atlas,
            fitted,
            &input.conds[v],
            &input.lit[v * nt..(v + 1) * nt],
        )
        .0
    };
    // 1. Per view: the re-solved values' difference to the observations, and the model's
    // luma (NaN where the view gave no correction).
    let mut model_luma = vec![f32::NAN; nv * nt];
    let mut deltas = vec![[0.0f32; 3]; nv * nt];
    let in_flight = wavetex_capture::unwrap::views_in_flight(
        input.capture,
        0..nv,
        input.unwrap.samples_per_axis,
    );
    let rows: &TexelViews = diffuse;
    let done: Vec<Result<(), Error>> =
        wavetex_capture::unwrap::with_views_in_flight(in_flight, || {
            model_luma
                .par_chunks_mut(nt)
                .zip(deltas.par_chunks_mut(nt))
                .enumerate()
                .map(|(v, (lum, delta))| {
                    let md = model(v);
                    let solved = solve_diffuse_with_prior(
                        input.capture,
                        input.mesh,
                        input.atlas,
                        v,
                        &md,
                        input.unwrap,
                        input.operators,
                    )?;
                    // A view without a filtered photograph has no diffuse image to re-solve:
                    // its observations stay, and it gives no correction.
                    let Some(x) = solved else { return Ok(()) };
                    let row = rows.view(v);
                    for t in (0..nt).filter(|&t| observed(v, t)) {
                        lum[t] = luma(&md[t]);
                        delta[t] = std::array::from_fn(|c| x[t][c] - row[t][c]);
                    }
                    Ok(())
                })
                .collect()
        });
    for r in done {
        r?;
    }
    // 2. Per texel: the gain, from the model's values and the corrections
    // `x - m = delta + observation - m` (lumas).
    let gains: Vec<Option<f32>> = (0..nt)
        .into_par_iter()
        .map(|t| {
            texel_gain(
                (0..nv)
                    .filter(|&v| observed(v, t) && !model_luma[v * nt + t].is_nan())
                    .map(|v| {
                        let i = v * nt + t;
                        let m = model_luma[i];
                        (m, luma(&deltas[i]) + luma(&rows.data[i]) - m)
                    }),
            )
        })
        .collect();
    drop(model_luma);
    // 3. Per view: the observations moved toward the re-solved values by the texel's gain
    // (gain 0 keeps them as they were).
    diffuse
        .data
        .par_chunks_mut(nt)
        .zip(deltas.par_chunks(nt))
        .enumerate()
        .for_each(|(v, (row, delta))| {
            for t in (0..nt).filter(|&t| observed(v, t)) {
                let g = gains[t].unwrap_or(0.0);
                row[t] = std::array::from_fn(|c| row[t][c] + g * delta[t][c]);
            }
        });
    let measured: Vec<f32> = gains.iter().flatten().copied().collect();
    let k = measured.len().max(1) as f64;
    Ok(RoundStats {
        mean_gain: measured.iter().map(|&g| f64::from(g)).sum::<f64>() / k,
        passed: measured.iter().filter(|&&g| g > 0.5).count() as f64 / k,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Uniform numbers in [-1, 1) from a fixed xorshift sequence (seeded, reproducible).
    fn uniform(state: &mut u64) -> f32 {
        *state ^= *state << 13;
        *state ^= *state >> 7;
        *state ^= *state << 17;
        (*state >> 40) as f32 / (1u64 << 23) as f32 - 1.0
    }

    /// A correction every view agrees on passes; corrections of random sign around zero
    /// mostly do not: for pure noise over `n` views `r^2 / var(r)` is an F(1, n - 1) variable,
    /// whose gain `max(0, 1 - 1/F)` averages 0.164 for 18 views (2 x 10^5 samples drawn with
    /// numpy).
    #[test]
    fn the_gain_passes_agreement_and_stops_noise() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let n = 18;
        let (mut agree_min, mut noise_sum) = (f32::MAX, 0.0f32);
        let texels = 2000;
        for _ in 0..texels {
            let m: Vec<f32> = (0..n).map(|_| 0.3 + 0.1 * uniform(&mut state)).collect();
            // Relative correction 10% with 1% scatter.
            let agreeing: Vec<(f32, f32)> = m
                .iter()
                .map(|&m| (m, 0.1 * m + 0.01 * m * uniform(&mut state)))
                .collect();
            let agree = texel_gain(agreeing.into_iter()).expect("gain");
            agree_min = agree_min.min(agree);
            // Zero-mean corrections a third of the model's values.
            let noise: Vec<f32> = (0..n).map(|_| 0.1 * uniform(&mut state)).collect();
            noise_sum += texel_gain(m.iter().copied().zip(noise)).expect("gain");
        }
        assert!(agree_min > 0.99, "agreeing views: least gain {agree_min}");
        let noise_mean = noise_sum / texels as f32;
        assert!(
            (0.1..0.23).contains(&noise_mean),
            "noise: mean gain {noise_mean} (0.164 expected)"
        );
        // Too few views, or no model signal: no gain measured.
        assert_eq!(
            texel_gain([(0.2f32, 0.01f32), (0.3, 0.02)].into_iter()),
            None
        );
        assert_eq!(texel_gain([(0.0f32, 0.01f32); 4].into_iter()), None);
    }
}
