//! Rate control: build to a target file size or a target input-view RMSE instead of a keep ratio.
//!
//! Both searches bisect `keep` on a log scale between [`RateParams::min_keep`] and
//! [`RateParams::max_keep`]: file bytes grow with `keep` and the input-view RMSE (scored as
//! [`crate::eval`] scores it: 8-bit sRGB over the object pixels) falls with it. Each probe is a
//! full [`build`]. The search stops as soon as a probe lands within [`RateParams::tolerance`] of
//! the target, and otherwise returns the closest probe on the safe side (no larger than a byte
//! target, no worse than an RMSE target) when there is one, the closest probe overall when there
//! is not; [`RateReport`] says which.

use serde::Serialize;
use wavetex_capture::Capture;

use crate::build::{build, BuildParams, Built};
use crate::eval::{capture_targets, score, Target};
use crate::model::RenderOptions;
use crate::progress::{NoProgress, Progress};
use crate::Error;

/// What to aim for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RateTarget {
    /// File size in bytes.
    Bytes(usize),
    /// RMSE of the input views (8-bit sRGB over object pixels).
    Rmse(f64),
}

/// Options of [`build_to_target`].
#[derive(Debug, Clone, PartialEq)]
pub struct RateParams {
    /// Relative tolerance (0.03 = within 3%).
    pub tolerance: f64,
    /// Most builds tried.
    pub max_probes: usize,
    /// Smallest keep tried (percent).
    pub min_keep: f64,
    /// Largest keep tried (percent).
    pub max_keep: f64,
}

impl Default for RateParams {
    fn default() -> Self {
        RateParams {
            tolerance: 0.03,
            max_probes: 14,
            min_keep: 0.02,
            max_keep: 100.0,
        }
    }
}

/// One build tried by the search.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Probe {
    /// Keep percentage.
    pub keep: f64,
    /// File bytes.
    pub bytes: usize,
    /// Input-view RMSE (8-bit sRGB), when the target needed it.
    pub rmse: Option<f64>,
}

/// What [`build_to_target`] did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RateReport {
    /// The target.
    pub target: RateTarget,
    /// Every build, in order.
    pub probes: Vec<Probe>,
    /// The chosen probe.
    pub chosen: Probe,
    /// Whether the chosen probe is within the tolerance of the target.
    pub within_tolerance: bool,
}

fn measure(
    capture: &Capture,
    base: &BuildParams,
    keep: f64,
    target: RateTarget,
    targets: &[Target],
) -> Result<(Built, Probe), Error> {
    let built = build(
        capture,
        &BuildParams {
            keep,
            ..base.clone()
        },
        &NoProgress,
    )?;
    let rmse = match target {
        RateTarget::Rmse(_) => Some(
            score(&built.model, targets, &RenderOptions::default())?
                .0
                .rmse8,
        ),
        RateTarget::Bytes(_) => None,
    };
    let probe = Probe {
        keep,
        bytes: built.bytes.len(),
        rmse,
    };
    Ok((built, probe))
}

/// Signed relative miss: positive when the probe uses more bytes (or has more error) than asked.
fn miss(p: &Probe, t: RateTarget) -> f64 {
    match t {
        RateTarget::Bytes(n) => p.bytes as f64 / n as f64 - 1.0,
        RateTarget::Rmse(r) => p.rmse.unwrap_or(f64::INFINITY) / r - 1.0,
    }
}

/// Builds `capture` with `base`'s options but the `keep` that meets `target`.
pub fn build_to_target(
    capture: &Capture,
    base: &BuildParams,
    target: RateTarget,
    params: &RateParams,
    progress: &dyn Progress,
) -> Result<(Built, RateReport), Error> {
    match target {
        RateTarget::Bytes(0) => {
            return Err(Error::invalid(
                &capture.source,
                "--target-bytes",
                "must be positive",
            ))
        }
        RateTarget::Rmse(r) if !(r.is_finite() && r > 0.0) => {
            return Err(Error::invalid(
                &capture.source,
                "--target-rmse",
                format!("must be a positive number, got {r}"),
            ))
        }
        _ => {}
    }
    let targets = match target {
        RateTarget::Rmse(_) => capture_targets(capture)?,
        RateTarget::Bytes(_) => Vec::new(),
    };
    if params.max_probes == 0 || !(params.min_keep > 0.0 && params.min_keep < params.max_keep) {
        return Err(Error::invalid(
            &capture.source,
            "rate control",
            "needs at least one probe and 0 < min_keep < max_keep",
        ));
    }
    let t0 = std::time::Instant::now();
    progress.begin("rate control", params.max_probes as u64);
    let (mut lo, mut hi) = (params.min_keep.ln(), params.max_keep.ln());
    let mut probes: Vec<Probe> = Vec::new();
    let mut best: Option<(Built, Probe)> = None;
    let better = |a: &Probe, b: &Probe| -> bool {
        // Prefer the safe side, then the smaller miss.
        let (ma, mb) = (miss(a, target), miss(b, target));
        let (sa, sb) = (ma <= 0.0, mb <= 0.0);
        if sa != sb {
            return sa;
        }
        ma.abs() < mb.abs()
    };
    for _ in 0..params.max_probes {
        let keep = ((lo + hi) / 2.0).exp();
        let (built, probe) = measure(capture, base, keep, target, &targets)?;
        progress.advance(1);
        probes.push(probe);
        let m = miss(&probe, target);
        let done = m.abs() <= params.tolerance;
        // Bytes rise with keep; error falls with it.
        let too_much = match target {
            RateTarget::Bytes(_) => m > 0.0,
            RateTarget::Rmse(_) => m < 0.0,
        };
        if too_much {
            hi = keep.ln();
        } else {
            lo = keep.ln();
        }
        // A probe within the tolerance ends the search and is the answer.
        let replace = done || best.as_ref().is_none_or(|(_, b)| better(&probe, b));
        if replace {
            best = Some((built, probe));
        }
        if done {
            break;
        }
    }
    progress.end("rate control", t0.elapsed().as_secs_f64());
    let (built, chosen) =
        best.ok_or_else(|| Error::invalid(&capture.source, "rate control", "no build was tried"))?;
    let within_tolerance = miss(&chosen, target).abs() <= params.tolerance;
    Ok((
        built,
        RateReport {
            target,
            probes,
            chosen,
            within_tolerance,
        },
    ))
}
