//! `wavetex capture check DIR [--json] [--dump OUT] [--patch-size N] [--allow-outside-paths]`:
//! validates a capture (every check `build` makes, `wavetex_capture::checks`), unwraps it onto
//! the atlas and prints a summary and the warnings (text, or one JSON object with `--json`).
//! All the work is in `wavetex_capture` (`summary`, `dump`); this module only formats. Also the
//! capture-reading options every command that reads a capture takes ([`ReadArgs`]).

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, Subcommand};
use wavetex_capture::mask::object_masks;
use wavetex_capture::roundtrip::round_trip;
use wavetex_capture::{dump, summary, unwrap, Capture, ReadParams, UnwrapParams, Warning};

/// How a capture is read (flattened into every command that reads one).
#[derive(Debug, Clone, Args)]
pub struct ReadArgs {
    /// Read images, masks, the white reference and the mesh also from outside the capture
    /// folder (after resolving symlinks); refused by default.
    #[arg(long)]
    pub allow_outside_paths: bool,
}

impl ReadArgs {
    /// The capture-reading options these arguments select.
    pub fn params(&self) -> ReadParams {
        ReadParams {
            allow_outside_paths: self.allow_outside_paths,
            ..ReadParams::default()
        }
    }
}

/// Prints the warnings of a capture to stderr, one line each, naming its `capture.json`.
pub fn print_warnings(capture: &Path, warnings: &[Warning]) {
    let file = wavetex::eval::capture_json(capture);
    for w in warnings {
        eprintln!("warning: {}: {w}", file.display());
    }
}

/// Views written by `--dump`.
const DUMP_VIEWS: usize = 3;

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
        #[arg(long, value_parser = clap::value_parser!(u32).range(2..=256))]
        patch_size: Option<u32>,
        #[command(flatten)]
        read: ReadArgs,
    },
}

pub fn run(cmd: CaptureCommand) -> anyhow::Result<()> {
    match cmd {
        CaptureCommand::Check {
            dir,
            json,
            dump: dump_dir,
            patch_size,
            read,
        } => {
            let capture = Capture::open_with(&dir, &read.params())?;
            if !json {
                print_warnings(&dir, &capture.warnings);
            }
            let mut params = UnwrapParams::default();
            params.atlas.patch_size = patch_size;
            let unwrapped = unwrap(&capture, &params);
            let masks = object_masks(&capture)?;
            let rt = round_trip(&capture, &unwrapped, &masks);
            let s = summary::summarize(&capture, &unwrapped, rt.mean_object_pixels);
            if json {
                let mut v = serde_json::to_value(&s)?;
                if let Some(o) = v.as_object_mut() {
                    o.insert("round_trip_rmse_srgb8".into(), rt.rmse_srgb8.into());
                    o.insert("warnings".into(), serde_json::to_value(&capture.warnings)?);
                }
                println!("{}", serde_json::to_string(&v)?);
            } else {
                println!("{s}");
                println!(
                    "round-trip RMSE             {:.3} (8-bit sRGB, object pixels)",
                    rt.rmse_srgb8
                );
            }
            if let Some(out) = dump_dir {
                wavetex::io::clean_stale_temps(&out)?;
                let files = dump::dump(&capture, &unwrapped, &out, DUMP_VIEWS)
                    .with_context(|| format!("writing dump to {}", out.display()))?;
                if !json {
                    println!("wrote {} files to {}", files.len(), out.display());
                }
            }
            Ok(())
        }
    }
}
