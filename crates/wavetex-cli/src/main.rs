//! The `wavetex` command-line tool: builds Wavelet-Texture models from turntable captures,
//! renders them, evaluates them and runs the demo. Each subcommand lives in its own module;
//! errors are reported once, here, through `anyhow`.

use clap::{Parser, Subcommand};

mod cmd_capture;
mod cmd_chunked;
mod cmd_eval;
mod cmd_fit;
mod cmd_model;
mod cmd_scan;
mod cmd_view;
mod progress;
mod spill;

/// Large blocks spill to scratch files when a build's budget says so ([`spill`]).
#[global_allocator]
static GLOBAL: spill::SpillAlloc = spill::SpillAlloc;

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
    /// Fit the reflection models and write the parameter maps (K_d, K_s, sigma, status) as PNGs.
    Fit(cmd_fit::FitArgs),
    /// Build a .wtex model from a capture.
    Build(cmd_model::BuildArgs),
    /// Render views of a model.
    Render(cmd_model::RenderArgs),
    /// View a model in the browser: a local server on 127.0.0.1 rendering each frame.
    View(cmd_view::ViewArgs),
    /// Show a model file's sections and options.
    Inspect(cmd_model::InspectArgs),
    /// Export a model as glTF 2.0 (.glb): mesh, UV layout, base colour, roughness and specular
    /// (KHR_materials_specular) textures, and a tangent-space normal map when the model has one.
    Export(cmd_model::ExportArgs),
    /// Build at several keep ratios and write an evaluation report.
    Eval(cmd_eval::EvalArgs),
    /// Write a synthetic capture with known ground truth.
    Synth(cmd_eval::SynthArgs),
    /// Each separation's diffuse error against a synthetic capture's truth, by viewing angle,
    /// and the input RMSE of its build.
    SeparationReport(cmd_eval::SeparationReportArgs),
    /// Run the whole method on an embedded synthetic capture and write a report.
    Demo(cmd_eval::DemoArgs),
    /// Range scans: align them into one frame, merge them into one mesh.
    #[command(subcommand)]
    Scan(cmd_scan::ScanCommand),
    /// Calibrate a camera from checkerboard photographs.
    Calibrate(cmd_scan::CalibrateArgs),
    /// Mesh tools: simplify a merged scan to a capture mesh.
    #[command(subcommand)]
    Mesh(cmd_scan::MeshCommand),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Capture(c) => cmd_capture::run(c),
        Command::Fit(a) => cmd_fit::run(a),
        Command::Build(a) => cmd_model::build(a),
        Command::Render(a) => cmd_model::render(a),
        Command::View(a) => cmd_view::run(a),
        Command::Inspect(a) => cmd_model::inspect(a),
        Command::Export(a) => cmd_model::export(a),
        Command::Eval(a) => cmd_eval::eval_cmd(a),
        Command::Synth(a) => cmd_eval::synth_cmd(a),
        Command::Demo(a) => cmd_eval::demo_cmd(a),
        Command::SeparationReport(a) => cmd_eval::separation_report_cmd(a),
        Command::Scan(c) => cmd_scan::run(c),
        Command::Calibrate(a) => cmd_scan::calibrate_cmd(a),
        Command::Mesh(c) => cmd_scan::mesh_run(c),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        // A closed pipe (`wavetex render ... | head`) is not an error worth reporting.
        Err(e)
            if e.chain().any(|c| {
                c.downcast_ref::<std::io::Error>()
                    .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            }) =>
        {
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
