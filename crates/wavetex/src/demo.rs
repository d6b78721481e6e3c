//! `wavetex demo`: the whole method on an embedded default. Synthesizes a capture (a bumpy,
//! textured blob on a turntable, with a GGX lobe and a little ambient light so the residual is
//! real), evaluates models at a few keep ratios against the input and held-out views, and writes
//! the report.

use std::path::{Path, PathBuf};

use crate::eval::{eval, EvalParams};
use crate::progress::Progress;
use crate::report::{EvalReport, ReportFiles};
use crate::synth::{synthesize, Lobe, SynthParams};
use crate::Error;

/// Options of [`demo`].
#[derive(Debug, Clone, PartialEq)]
pub struct DemoParams {
    /// The synthetic capture.
    pub synth: SynthParams,
    /// Keep percentages.
    pub keeps: Vec<f64>,
}

impl Default for DemoParams {
    fn default() -> Self {
        let mut synth = SynthParams::default();
        synth.effects.lobe = Lobe::GgxFresnel {
            alpha: 0.15,
            f0: 0.04,
        };
        synth.effects.ambient = 0.03;
        Self {
            synth,
            keeps: vec![0.5, 2.0, 10.0, 50.0, 100.0],
        }
    }
}

impl DemoParams {
    /// A reduced demo for CI and tests: smaller images, fewer views and keep ratios.
    pub fn reduced() -> Self {
        let mut p = Self::default();
        p.synth.rig.size = 48;
        p.synth.views = 12;
        p.synth.rings = 10;
        p.keeps = vec![2.0, 100.0];
        p
    }
}

/// What [`demo`] produced.
#[derive(Debug, Clone)]
pub struct DemoOutput {
    /// The synthetic capture folder.
    pub capture: PathBuf,
    /// The report folder.
    pub report_dir: PathBuf,
    /// The report.
    pub report: EvalReport,
    /// Files written.
    pub files: ReportFiles,
}

/// Runs the demo into `out` (`out/capture`, `out/report`).
pub fn demo(out: &Path, params: &DemoParams, progress: &dyn Progress) -> Result<DemoOutput, Error> {
    let capture = out.join("capture");
    let report_dir = out.join("report");
    synthesize(&capture, &params.synth)?;
    let ep = EvalParams {
        keeps: params.keeps.clone(),
        ..EvalParams::default()
    };
    let (report, files) = eval(&capture, &ep, &report_dir, progress)?;
    Ok(DemoOutput {
        capture,
        report_dir,
        report,
        files,
    })
}
