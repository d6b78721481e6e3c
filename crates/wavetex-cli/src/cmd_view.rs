//! `wavetex view`: the local browser viewer of a model ([`wavetex_viewer`]).

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use wavetex::model::{DecodeParams, Model};

use crate::cmd_model::{limits_for, parse_size};

/// `wavetex view`.
#[derive(Debug, Args)]
pub struct ViewArgs {
    /// Model file.
    pub model: PathBuf,
    /// The capture (folder or capture.json) or a views document whose first view's camera and
    /// light the viewer starts from (default: a camera framing the object from the first
    /// captured camera position).
    #[arg(long)]
    pub views: Option<PathBuf>,
    /// Port on 127.0.0.1 (0: any free port).
    #[arg(long, default_value_t = 8765)]
    pub port: u16,
    /// Image size WIDTHxHEIGHT (default: the capture's, longer side 512).
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Antialiasing: sub-samples per pixel axis.
    #[arg(long, default_value_t = wavetex_viewer::ViewerParams::default().samples_per_axis,
          value_parser = clap::value_parser!(u32).range(1..=8))]
    pub samples: u32,
    /// Open the page in the default browser (xdg-open / open / start).
    #[arg(long, conflicts_with = "no_open")]
    pub open: bool,
    /// Do not open a browser (the default; for scripts that say so).
    #[arg(long)]
    pub no_open: bool,
    /// Most memory decoding the model may take (as `inspect --max-memory`).
    #[arg(long, value_parser = wavetex::memory::parse_bytes, default_value = "1G")]
    pub max_memory: u64,
}

/// Largest estimated whole decode `view` starts with (about 2.5-3 s to decode on this project's
/// 2-core machine: spot-36 at keep 2, 73 MB estimated, decodes in 0.76 s; a 116,598-texel,
/// 72-view model, 594 MB estimated, in 5.3-6.6 s); a larger model is viewed with its residual
/// on demand.
const VIEW_WHOLE_DECODE_BYTES: u64 = 256 << 20;

pub fn run(args: ViewArgs) -> anyhow::Result<()> {
    let limits = limits_for(args.max_memory);
    let open = |params: &DecodeParams| {
        Model::open_params(&args.model, params)
            .with_context(|| format!("reading model {}", args.model.display()))
    };
    let mut model = open(&DecodeParams::on_demand(limits))?;
    // A viewer renders frames without end: the residual decoded whole when that fits the budget
    // and stays quick to decode (each frame then blends decoded views: 0.1 ms, against 3 ms per
    // frame and 15-20 ms each time a new captured view comes in on demand), else on demand.
    if wavetex::model::whole_decode_estimate(&model.meta)
        <= limits.max_alloc.min(VIEW_WHOLE_DECODE_BYTES)
    {
        model = open(&DecodeParams::for_rendering(limits, usize::MAX))?;
    }
    let base = match &args.views {
        None => None,
        Some(p) => {
            let file = wavetex::eval::capture_json(p);
            let views = wavetex_capture::spec::load_views(&file)?;
            views.first().map(|v| (v.camera, v.light))
        }
    };
    let name = args.model.file_name().map_or_else(
        || args.model.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let viewer = wavetex_viewer::Viewer::new(
        model,
        name,
        base,
        wavetex_viewer::ViewerParams {
            size: args.size,
            samples_per_axis: args.samples,
            ..wavetex_viewer::ViewerParams::default()
        },
    )?;
    let server = wavetex_viewer::Server::bind(viewer, args.port)?;
    let url = server.url();
    {
        use std::io::Write;
        let mut out = std::io::stdout().lock();
        writeln!(out, "wavetex view: {url}  (Ctrl-C stops)")?;
        out.flush()?;
    }
    if args.open {
        open_browser(&url);
    }
    server.serve();
    Ok(())
}

/// Starts the platform's URL opener without waiting for it; a failure is reported, not fatal.
fn open_browser(url: &str) {
    let opener = if cfg!(target_os = "macos") {
        "open"
    } else if cfg!(windows) {
        "explorer"
    } else {
        "xdg-open"
    };
    if let Err(e) = std::process::Command::new(opener)
        .arg(url)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
    {
        eprintln!("--open: could not start {opener} ({e}); open {url} yourself");
    }
}
