//! `wavetex capture check DIR [--json] [--dump OUT]`.

use std::path::PathBuf;

use clap::Subcommand;

#[derive(Debug, Subcommand)]
pub enum CaptureCommand {
    /// Validate a capture and print a summary.
    Check {
        /// Capture folder (holding capture.json).
        dir: PathBuf,
        /// Print the summary as one JSON object.
        #[arg(long)]
        json: bool,
        /// Write unwrapped atlases and re-renderings of a few views as PNGs here.
        #[arg(long)]
        dump: Option<PathBuf>,
        /// Force one patch size (texels per square side) for every triangle pair.
        #[arg(long)]
        patch_size: Option<u32>,
    },
}

pub fn run(cmd: CaptureCommand) -> anyhow::Result<()> {
    match cmd {
        CaptureCommand::Check { dir, .. } => {
            anyhow::bail!("capture check is not implemented yet ({})", dir.display())
        }
    }
}
