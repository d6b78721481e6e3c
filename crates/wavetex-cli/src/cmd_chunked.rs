//! `wavetex build --work DIR`: the build as stages in a work folder ([`wavetex::chunked`]), one
//! stage per process for a cluster's job array (`--stage`, `--chunk`), or all of them in turn,
//! resuming from the work files already there.

use std::path::PathBuf;

use clap::{Args, ValueEnum};
use wavetex::chunked::{run_all, run_stage, Chunk, Outcome, Stage};
use wavetex::BuildParams;
use wavetex_capture::Capture;

use crate::cmd_model::BuildArgs;
use crate::progress::Bars;

/// A stage of a chunked build.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum StageArg {
    /// Unwrap one chunk of the views (with --chunk INDEX/COUNT).
    Unwrap,
    /// Merge the unwrapped chunks; fit and code the reflection model (one job).
    Fit,
    /// The residual of one chunk of the views (with --chunk INDEX/COUNT).
    Residual,
    /// Merge the residual chunks, code them and write the model (one job).
    Encode,
}

impl From<StageArg> for Stage {
    fn from(s: StageArg) -> Stage {
        match s {
            StageArg::Unwrap => Stage::Unwrap,
            StageArg::Fit => Stage::Fit,
            StageArg::Residual => Stage::Residual,
            StageArg::Encode => Stage::Encode,
        }
    }
}

/// The chunked build's options of `wavetex build`.
#[derive(Debug, Args)]
pub struct ChunkedArgs {
    /// Build in stages that keep their results in this work folder (one folder per build); the
    /// model is byte-identical to a one-shot build's. Without --stage, every stage runs here in
    /// turn, and a build that was interrupted resumes from the chunks it finished.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["target_rmse", "target_bytes"])]
    pub work: Option<PathBuf>,
    /// Run one stage only, as one job of a cluster's job array (deploy/slurm.sh,
    /// deploy/k8s-indexed-job.yaml): unwrap and residual per chunk of the views, fit and encode
    /// once each, in that order. Every job takes the same arguments besides --stage and --chunk.
    #[arg(long, value_enum, requires = "work")]
    pub stage: Option<StageArg>,
    /// With --stage unwrap or residual: which chunk of the views, INDEX/COUNT with INDEX from
    /// 0 (Slurm's SLURM_ARRAY_TASK_ID, Kubernetes' JOB_COMPLETION_INDEX).
    #[arg(long, value_name = "INDEX/COUNT", requires = "stage")]
    pub chunk: Option<Chunk>,
    /// With --work and no --stage: chunks per chunked stage (default 4, at most one per view).
    #[arg(long, value_name = "N", requires = "work", conflicts_with = "stage")]
    pub chunks: Option<usize>,
}

/// `wavetex build --work DIR [--stage S [--chunk i/N]]`.
pub fn build(args: &BuildArgs, params: &BuildParams) -> anyhow::Result<()> {
    let c = &args.chunked;
    let Some(work) = c.work.as_deref() else {
        anyhow::bail!("--work: a chunked build needs a work folder");
    };
    let bars = Bars::new(args.quiet);
    let mut read = args.open_params();
    if c.stage.is_some() {
        // One job of many: it decodes the photographs of its own chunk, where they are used.
        read.read_images_at_open = false;
    }
    let capture = Capture::open_with(&args.capture, &read)?;
    if !args.quiet {
        crate::cmd_capture::print_warnings(&args.capture, &capture.warnings);
        crate::cmd_model::print_memory_plan(&capture);
    }
    wavetex::io::clean_stale_temps(work)?;
    let (outcome, skipped) = match c.stage {
        Some(stage) => (
            run_stage(&capture, params, work, stage.into(), c.chunk, &bars)?,
            Vec::new(),
        ),
        None => {
            let chunks = c.chunks.unwrap_or_else(|| capture.views.len().clamp(1, 4));
            if chunks == 0 {
                anyhow::bail!("--chunks: must be at least 1");
            }
            run_all(&capture, params, work, chunks, &bars)?
        }
    };
    if !args.quiet {
        for s in &skipped {
            eprintln!("  done earlier: {}", s.display());
        }
    }
    match outcome {
        Outcome::Wrote(path) => {
            if !args.quiet {
                eprintln!("  wrote {}", path.display());
                crate::cmd_model::print_spill_summary();
            }
        }
        Outcome::Model { bytes, report } => {
            wavetex::io::clean_stale_temps(wavetex::io::parent_dir(&args.output))?;
            wavetex::io::write_atomic(&args.output, &bytes)?;
            if !args.quiet {
                crate::cmd_model::print_build_summary(&args.output, &report, params.keep);
                crate::cmd_model::print_spill_summary();
            }
        }
    }
    Ok(())
}
