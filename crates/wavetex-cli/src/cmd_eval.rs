//! `wavetex eval`, `wavetex synth` and `wavetex demo`.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, ValueEnum};
use wavetex::demo::{demo, DemoParams};
use wavetex::eval::{eval, EvalParams};
use wavetex::report::EvalReport;
use wavetex::synth::{synthesize, Lobe, Shape, SynthParams};

use crate::cmd_model::{LayoutArg, ResidualArg};
use crate::progress::Bars;

/// `wavetex eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Capture folder.
    pub capture: PathBuf,
    /// Held-out views (default: heldout.json in the capture folder, if any).
    #[arg(long)]
    pub heldout: Option<PathBuf>,
    /// Keep percentages, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "0.4,2,10,26,50,100")]
    pub keep: Vec<f64>,
    /// Wavelet.
    #[arg(long, default_value = "db4", long_help = wavetex_wavelet::WAVELET_NAMES)]
    pub wavelet: String,
    /// Residual components to code.
    #[arg(long, value_enum, default_value = "unfiltered")]
    pub residual: ResidualArg,
    #[command(flatten)]
    pub domain: crate::cmd_model::DomainArgs,
    /// Transform layout of the residual and the parameter maps.
    #[arg(long, value_enum, default_value = "surface")]
    pub layout: LayoutArg,
    #[command(flatten)]
    pub normals: crate::cmd_model::ShadingArgs,
    /// Report folder.
    #[arg(short, long)]
    pub output: PathBuf,
    /// JSON file with external rate/distortion points to draw beside ours:
    /// `[{"label": "AV1", "bytes": 18500, "rmse8": 5.03}, ...]`.
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Also code each build's residual with these codecs, comma separated (the paper's Table 1):
    /// wavelet, wavelet-patches (the paper's per-patch 3-D DWT on the same residual),
    /// wavelet-paper (the paper's exact mode: per-triangle patches, separate components, a build
    /// of its own), pca (per patch, Eigen-Texture), pca-class (one basis per
    /// patch size class), tucker (N-mode SVD over views x texels x colour), tucker-class (one per patch size class), dct (3-D per patch),
    /// laplacian (pyramid per patch sequence). One curve per codec in report.json and the plots.
    /// The builds then code a linear residual (--residual-domain linear), as every codec does.
    #[arg(long)]
    pub codec: Option<String>,
    /// With --codec: also code the unwrapped images themselves without a reflection model (as
    /// Eigen-Texture does), one CODEC-raw curve per codec (files without parameter maps; relit
    /// views cannot be relit and render black).
    #[arg(long, requires = "codec")]
    pub raw: bool,
    /// Quantizer step of the basis codecs' unit basis vectors, times the square root of their
    /// length (with --codec).
    #[arg(long)]
    pub basis_step: Option<f32>,
    /// Print nothing but errors (no progress bars, no summary).
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub read: crate::cmd_capture::ReadArgs,
    #[command(flatten)]
    pub memory: crate::cmd_model::MemoryArgs,
}

fn print_codecs(r: &EvalReport) {
    if r.codecs.is_empty() {
        return;
    }
    let f = |s: Option<wavetex::report::ImageScore>| {
        s.map_or("-".to_string(), |h| format!("{:.2}", h.rmse8))
    };
    println!(
        "{:>16} {:>6} {:>9} {:>9} {:>9} {:>7} {:>7} {:>7}",
        "codec", "keep%", "bytes", "RESD", "residual", "input", "novel", "relit"
    );
    for c in &r.codecs {
        for p in &c.points {
            println!(
                "{:>16} {:>6} {:>9} {:>9} {:>9.3} {:>7.2} {:>7} {:>7}",
                c.codec,
                p.keep,
                p.bytes,
                p.sections.get("RESD").copied().unwrap_or(0),
                p.residual_rmse_coded.unwrap_or(p.residual_rmse.diffuse),
                p.input.rmse8,
                f(p.heldout_novel),
                f(p.heldout_relit)
            );
        }
    }
}

fn print_report(r: &EvalReport) {
    let f = |s: Option<wavetex::report::ImageScore>| {
        s.map_or("-".to_string(), |h| format!("{:.2}", h.rmse8))
    };
    if let Some(m) = &r.model_only {
        println!(
            "reflection model alone: RMSE {:.2} ({:.1} dB) on the input views, {} on novel views, {} on relit views",
            m.rmse8,
            m.psnr,
            f(r.model_only_novel),
            f(r.model_only_relit)
        );
    }
    println!(
        "{:>6} {:>9} {:>7} {:>7} {:>9} {:>9} {:>7} {:>7} {:>7} {:>7}",
        "keep%",
        "bytes",
        "ratio",
        "bits/c",
        "res.diff",
        "res.spec",
        "input",
        "PSNR",
        "novel",
        "relit"
    );
    for p in &r.points {
        println!(
            "{:>6} {:>9} {:>7.1} {:>7.2} {:>9.3} {:>9.3} {:>7.2} {:>7.2} {:>7} {:>7}",
            p.keep,
            p.bytes,
            p.ratio,
            p.bits_per_coefficient,
            p.residual_rmse.diffuse,
            p.residual_rmse.specular,
            p.input.rmse8,
            p.input.psnr,
            f(p.heldout_novel),
            f(p.heldout_relit)
        );
    }
    println!("(RMSE in 8-bit sRGB over object pixels; residual RMSE per component in 8-bit linear units)");
}

pub fn eval_cmd(args: EvalArgs) -> anyhow::Result<()> {
    if args.keep.iter().any(|k| !(*k > 0.0 && *k <= 100.0)) {
        anyhow::bail!(
            "--keep: every value must be in (0, 100], got {:?}",
            args.keep
        );
    }
    wavetex_wavelet::Wavelet::from_name(&args.wavelet)
        .map_err(|e| anyhow::anyhow!("--wavelet {}: {e}", args.wavelet))?;
    let mut p = EvalParams {
        keeps: args.keep.clone(),
        heldout: args.heldout.clone(),
        read: args
            .memory
            .read_params(&args.read, wavetex::io::parent_dir(&args.output)),
        ..EvalParams::default()
    };
    p.build.wavelet = args.wavelet.clone();
    p.build.layout = args.layout.into();
    args.normals.apply(&mut p.build)?;
    p.build.residual = args.residual.into();
    args.domain.apply(&mut p.build)?;
    if let Some(list) = &args.codec {
        p.codecs = wavetex::table1::Codec::parse_list(list)?;
    }
    p.raw = args.raw;
    if let Some(b) = args.basis_step {
        if !(b.is_finite() && b > 0.0) {
            anyhow::bail!("--basis-step: must be a positive number, got {b}");
        }
        p.basis_step = b;
    }
    if let Some(f) = &args.reference {
        let text =
            std::fs::read_to_string(f).with_context(|| format!("reading {}", f.display()))?;
        p.reference = serde_json::from_str(&text).with_context(|| {
            format!(
                "{}: expected [{{\"label\", \"bytes\", \"rmse8\"}}, ...]",
                f.display()
            )
        })?;
    }
    let bars = Bars::new(args.quiet);
    wavetex::io::clean_stale_temps(&args.output)?;
    let (report, files) = eval(&args.capture, &p, &args.output, &bars)?;
    if !args.quiet {
        print_report(&report);
        print_codecs(&report);
        println!("report: {}", files.index.display());
        crate::cmd_model::print_spill_summary();
    }
    Ok(())
}

/// Lobe choice for `synth`.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum LobeArg {
    /// The method's Torrance–Sparrow lobe.
    TorranceSparrow,
    /// GGX with Fresnel.
    Ggx,
}

/// `wavetex synth`.
/// Procedural shapes of `synth`.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ShapeArg {
    /// A sphere of radius 0.5.
    Sphere,
    /// A torus standing on the turntable.
    Torus,
    /// A sphere with smooth low-frequency bumps.
    Blob,
    /// The blob with fine bumps a coarse mesh cannot follow (try with --mesh-faces).
    Bumpy,
}

impl From<ShapeArg> for Shape {
    fn from(a: ShapeArg) -> Self {
        match a {
            ShapeArg::Sphere => Shape::Sphere,
            ShapeArg::Torus => Shape::Torus,
            ShapeArg::Blob => Shape::Blob,
            ShapeArg::Bumpy => Shape::Bumpy,
        }
    }
}

/// Filters of `synth`.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum FilterArg {
    /// Crossed circular polarizers (the paper's).
    Circular,
    /// Crossed linear polarizers (Shibata's; add --parallel for a parallel pair too).
    Linear,
    /// No filters: unfiltered photographs only.
    None,
}

#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Output capture folder.
    pub output: PathBuf,
    /// Procedural shape (ignored with --mesh).
    #[arg(long, value_enum, default_value = "blob")]
    pub shape: ShapeArg,
    /// Mesh file (OBJ/PLY) instead of a procedural shape.
    #[arg(long)]
    pub mesh: Option<PathBuf>,
    /// Write a mesh of about N triangles, simplified from a finer rendered surface (try
    /// --shape bumpy); truth.json then holds the fine normals.
    #[arg(long, value_name = "N")]
    pub mesh_faces: Option<u32>,
    /// Views over one turn.
    #[arg(long, default_value_t = 24)]
    pub views: u32,
    /// Image side in pixels.
    #[arg(long, default_value_t = 96)]
    pub size: u32,
    /// Specular lobe.
    #[arg(long, value_enum, default_value_t = LobeArg::TorranceSparrow)]
    pub lobe: LobeArg,
    /// A second specular coating `KS,SIGMA` (grey `K_s`, lobe width in radians) over a coarse
    /// checker of the surface: an object of two materials.
    #[arg(long, value_name = "KS,SIGMA", value_parser = parse_coat)]
    pub second_coat: Option<wavetex::synth::Coat>,
    /// Ambient light (fraction of the point light's irradiance).
    #[arg(long, default_value_t = 0.0)]
    pub ambient: f64,
    /// No cast shadows.
    #[arg(long)]
    pub no_shadows: bool,
    /// Sensor noise standard deviation (linear, full scale = 1).
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// 8-bit PNGs instead of 16-bit.
    #[arg(long)]
    pub eight_bit: bool,
    /// Exposure multiplier (above 1 clips highlights).
    #[arg(long, default_value_t = 1.0)]
    pub exposure: f64,
    /// Fraction of the specular reflection leaking through the filters.
    #[arg(long, default_value_t = 0.0)]
    pub leak: f64,
    /// Filters in front of the light and the camera (the diffuse's Fresnel polarization is
    /// modelled: linear filters pass 1 + P cos 2phi of it, circular ones all of it).
    #[arg(long, value_enum, default_value = "circular")]
    pub filter: FilterArg,
    /// Refractive index of the object's surface (degree of polarization of the diffuse).
    #[arg(long, default_value_t = wavetex::polarization::DEFAULT_IOR)]
    pub ior: f64,
    /// Transmission axis of the camera's crossed linear polarizer, degrees from the image's
    /// +x axis toward +y.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub analyzer_deg: f64,
    /// With --filter linear: also photograph through parallel linear polarizers.
    #[arg(long)]
    pub parallel: bool,
    /// Noise seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Replace an existing capture folder (one holding a capture.json): the new capture is
    /// written beside it and takes its place, so nothing of the old one is left.
    #[arg(long)]
    pub force: bool,
    /// Print nothing but errors.
    #[arg(long)]
    pub quiet: bool,
}

/// `--second-coat KS,SIGMA`: both finite, `KS` >= 0, `SIGMA` in (0, 1.5].
fn parse_coat(s: &str) -> Result<wavetex::synth::Coat, String> {
    let (k, w) = s
        .split_once(',')
        .ok_or_else(|| format!("expected KS,SIGMA, got {s:?}"))?;
    let ks: f64 = k.trim().parse().map_err(|e| format!("KS {k:?}: {e}"))?;
    let sigma: f64 = w.trim().parse().map_err(|e| format!("SIGMA {w:?}: {e}"))?;
    if !(ks.is_finite() && ks >= 0.0) {
        return Err(format!("KS must be finite and >= 0, got {ks}"));
    }
    if !(sigma > 0.0 && sigma <= 1.5) {
        return Err(format!("SIGMA must be in (0, 1.5] radians, got {sigma}"));
    }
    Ok(wavetex::synth::Coat { ks: [ks; 3], sigma })
}

/// Whether `dir` exists and holds anything.
fn non_empty(dir: &std::path::Path) -> anyhow::Result<bool> {
    match std::fs::read_dir(dir) {
        Ok(mut it) => Ok(it.next().is_some()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(false),
        Err(e) if e.kind() == std::io::ErrorKind::NotADirectory || dir.is_file() => {
            anyhow::bail!("{}: exists and is not a folder", dir.display())
        }
        Err(e) => Err(anyhow::Error::new(e).context(format!("reading {}", dir.display()))),
    }
}

pub fn synth_cmd(a: SynthArgs) -> anyhow::Result<()> {
    if a.views == 0 || a.size < 8 || a.size > 4096 {
        anyhow::bail!("--views must be positive and --size in 8..=4096");
    }
    let mut p = SynthParams {
        shape: a.shape.into(),
        mesh_file: a.mesh.clone(),
        views: a.views,
        mesh_faces: a.mesh_faces,
        seed: a.seed,
        ..SynthParams::default()
    };
    p.rig.size = a.size;
    p.materials.second_coat = a.second_coat;
    p.effects.lobe = match a.lobe {
        LobeArg::TorranceSparrow => Lobe::TorranceSparrow,
        LobeArg::Ggx => Lobe::GgxFresnel {
            alpha: 0.15,
            f0: 0.04,
        },
    };
    p.effects.ambient = a.ambient;
    p.effects.shadows = !a.no_shadows;
    p.effects.noise = a.noise;
    p.effects.quantize8 = a.eight_bit;
    p.effects.exposure = a.exposure;
    p.effects.leak = a.leak;
    p.filter = match a.filter {
        FilterArg::Circular => wavetex::polarization::Filter::Circular,
        FilterArg::Linear => wavetex::polarization::Filter::Linear,
        FilterArg::None => wavetex::polarization::Filter::None,
    };
    p.ior = a.ior;
    p.analyzer_deg = a.analyzer_deg;
    p.parallel = a.parallel;
    let out = if !non_empty(&a.output)? {
        synthesize(&a.output, &p)?
    } else if !a.force {
        anyhow::bail!(
            "{}: the folder exists and is not empty; synth writes only into a new or empty \
             folder (--force replaces an earlier capture folder)",
            a.output.display()
        );
    } else if !a.output.join("capture.json").is_file() {
        anyhow::bail!(
            "{}: --force replaces only a capture folder, and this one holds no capture.json; \
             nothing was removed",
            a.output.display()
        );
    } else {
        replace_capture(&a.output, &p)?
    };
    if !a.quiet {
        println!("capture: {}", out.capture_json.display());
        if let Some(h) = out.heldout_json {
            println!("held-out views: {}", h.display());
        }
    }
    Ok(())
}

/// Synthesizes into a new folder beside `dir`, then swaps it in for `dir` (renames: the old
/// folder moves aside and is removed only once the new one is in place).
fn replace_capture(
    dir: &std::path::Path,
    p: &SynthParams,
) -> anyhow::Result<wavetex::synth::SynthOutput> {
    let parent = wavetex::io::parent_dir(dir);
    let fresh = tempfile::Builder::new()
        .prefix(".wavetex-tmp-synth")
        .tempdir_in(parent)
        .with_context(|| format!("creating a folder in {}", parent.display()))?;
    synthesize(fresh.path(), p)?;
    let old = tempfile::Builder::new()
        .prefix(".wavetex-tmp-old")
        .tempdir_in(parent)
        .with_context(|| format!("creating a folder in {}", parent.display()))?;
    let aside = old.path().join("capture");
    std::fs::rename(dir, &aside).with_context(|| format!("moving {} aside", dir.display()))?;
    let fresh = fresh.keep();
    if let Err(e) = std::fs::rename(&fresh, dir) {
        // Put the old capture back; the new one stays in its temporary folder.
        let _ = std::fs::rename(&aside, dir);
        return Err(anyhow::Error::new(e).context(format!(
            "moving the new capture {} to {}",
            fresh.display(),
            dir.display()
        )));
    }
    drop(old); // removes the old capture
               // The paths of the output name the final folder.
    Ok(wavetex::synth::SynthOutput {
        dir: dir.to_path_buf(),
        capture_json: dir.join("capture.json"),
        heldout_json: Some(dir.join("heldout.json")).filter(|h| h.is_file()),
    })
}

/// `wavetex demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(long, default_value = "wavetex-demo")]
    pub out: PathBuf,
    /// A reduced, faster demo (smaller images, fewer views).
    #[arg(long)]
    pub reduced: bool,
    /// Print nothing but errors (no progress bars, no summary).
    #[arg(long)]
    pub quiet: bool,
}

pub fn demo_cmd(a: DemoArgs) -> anyhow::Result<()> {
    let t = std::time::Instant::now();
    let params = if a.reduced {
        DemoParams::reduced()
    } else {
        DemoParams::default()
    };
    let bars = Bars::new(a.quiet);
    let out = demo(&a.out, &params, &bars)?;
    if !a.quiet {
        print_report(&out.report);
        println!("synthetic capture: {}", out.capture.display());
        println!("report:            {}", out.files.index.display());
        println!("demo finished in {:.1} s", t.elapsed().as_secs_f64());
    }
    Ok(())
}

/// `wavetex separation-report`.
#[derive(Debug, Args)]
pub struct SeparationReportArgs {
    /// Synthetic capture folder (with `truth.json` and its true diffuse images).
    pub capture: PathBuf,
    /// Separations to compare, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "circular,linear,color,multiview"
    )]
    pub methods: Vec<String>,
    /// Build every method to this file size (bytes; bisection on keep) instead of at --keep.
    #[arg(long)]
    pub target_bytes: Option<usize>,
    /// Keep percentage without --target-bytes.
    #[arg(long, default_value_t = 2.0)]
    pub keep: f64,
    /// Refractive index for --separation linear's correction (0: Shibata's plain split).
    #[arg(long, default_value_t = wavetex::polarization::DEFAULT_IOR)]
    pub diffuse_ior: f64,
    /// Also write the report as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    #[command(flatten)]
    pub read: crate::cmd_capture::ReadArgs,
    // The memory budget (scratch files beside `--json`, else in the working folder).
    #[command(flatten)]
    pub memory: crate::cmd_model::MemoryArgs,
}

pub fn separation_report_cmd(a: SeparationReportArgs) -> anyhow::Result<()> {
    use wavetex::sepreport::{separation_report, write_report, SepReportParams};
    let scratch = a
        .json
        .as_deref()
        .map_or(std::path::Path::new("."), wavetex::io::parent_dir);
    let capture =
        wavetex_capture::Capture::open_with(&a.capture, &a.memory.read_params(&a.read, scratch))?;
    let methods = a
        .methods
        .iter()
        .map(|m| m.parse::<wavetex::Separation>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| anyhow::anyhow!("--methods: {e}"))?;
    if !(a.diffuse_ior == 0.0 || (a.diffuse_ior > 1.0 && a.diffuse_ior <= 4.0)) {
        anyhow::bail!(
            "--diffuse-ior: 0 (no correction) or a refractive index in (1, 4], got {}",
            a.diffuse_ior
        );
    }
    let mut params = SepReportParams {
        methods,
        target_bytes: a.target_bytes,
        ..SepReportParams::default()
    };
    params.build.keep = a.keep;
    params.build.separation_params.linear_ior = a.diffuse_ior;
    let report = separation_report(&capture, &params, &wavetex::NoProgress)?;
    print!("{report}");
    if let Some(p) = &a.json {
        write_report(p, &report)?;
    }
    crate::cmd_model::print_spill_summary();
    Ok(())
}
