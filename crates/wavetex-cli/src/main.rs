//! The `wavetex` command-line tool: builds Wavelet-Texture models from turntable captures,
//! renders them, evaluates them and runs the demo. Each subcommand lives in its own module;
//! errors are reported once, here, through `anyhow`.

use clap::{Parser, Subcommand};

mod cmd_capture;

/// Photographs of a real object in, a small renderable appearance model out.
#[derive(Debug, Parser)]
#[command(name = "wavetex", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Inspect and validate a capture folder.
    #[command(subcommand)]
    Capture(cmd_capture::CaptureCommand),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Capture(c) => cmd_capture::run(c),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
