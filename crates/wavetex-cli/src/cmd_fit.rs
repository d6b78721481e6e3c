//! `wavetex fit CAPTURE --dump OUT`: fit the reflection models, write the parameter maps
//! (`kd.png`, `ks.png`, `sigma.png`, `status.png`) and `summary.json`, and print the model-only
//! figures.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use wavetex::fitdump::{fit_dump, FitDumpParams, FitSummary};
use wavetex_capture::Capture;

/// `wavetex fit`.
#[derive(Debug, Args)]
pub struct FitArgs {
    /// Capture folder (or its capture.json).
    pub capture: PathBuf,
    /// Output folder for the parameter maps and summary.json (created if missing).
    #[arg(long)]
    pub dump: PathBuf,
    /// Print the summary as JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Print nothing but errors (the maps and summary.json are still written).
    #[arg(long, conflicts_with = "json")]
    pub quiet: bool,
    #[command(flatten)]
    pub normals: crate::cmd_model::ShadingArgs,
    #[command(flatten)]
    pub read: crate::cmd_capture::ReadArgs,
    #[command(flatten)]
    pub memory: crate::cmd_model::MemoryArgs,
}

fn rgb(a: [f32; 3]) -> String {
    format!("{:.4} {:.4} {:.4}", a[0], a[1], a[2])
}

fn print_text(s: &FitSummary, args: &FitArgs) {
    let t = &s.texels;
    println!(
        "capture {} (maps as fitted; the figures use the maps as a default build codes them)",
        s.capture
    );
    println!(
        "texels: {} used of {}; fitted {}, interpolated {}, diffuse-only {}, unobserved {}",
        t.used, t.total, t.fitted, t.interpolated, t.diffuse_only, t.unobserved
    );
    let m = &s.maps;
    println!("K_d range: {} .. {}", rgb(m.kd_min), rgb(m.kd_max));
    println!(
        "K_s range: {} .. {}; ks.png scale x{:.4} (99th percentile {:.4} = white)",
        rgb(m.ks_min),
        rgb(m.ks_max),
        m.ks_scale,
        m.ks_p99
    );
    println!(
        "sigma range: {:.4} .. {:.4} rad (sigma.png black .. white)",
        m.sigma_min, m.sigma_max
    );
    let p = &s.fit.precision;
    println!(
        "specular noise level {:.5}; standard errors (median of {} fitted texels): K_s luma \
         {:.5}, sigma {:.4} rad",
        s.fit.noise_level, p.texels, p.ks_se, p.sigma_se
    );
    if let Some(m) = &s.fit.materials {
        println!("specular: {}", crate::cmd_model::describe_materials(m));
    }
    if let Some(h) = s.normals.as_ref().and_then(|n| n.highlights) {
        println!(
            "normals: {} texels refined from their highlights (change median {:.1} deg, p90 \
             {:.1}; specular RMS {:.4} -> {:.4}), {} neighbours took their correction",
            h.searched, h.change_median_deg, h.change_p90_deg, h.rms_before, h.rms_after, h.filled
        );
    }
    let r = &s.patch_rmse;
    println!(
        "patch-space model-only RMSE (decoded parameters, {} observed texel-views):",
        t.observed_texel_views
    );
    println!(
        "  diffuse  {:.3} (8-bit linear)  {:.3} (8-bit sRGB)",
        r.diffuse_linear8[3], r.diffuse_srgb8[3]
    );
    println!(
        "  specular {:.3} (8-bit linear)  {:.3} (8-bit sRGB)",
        r.specular_linear8[3], r.specular_srgb8[3]
    );
    println!("  total    {:.3} (8-bit linear)", r.total_linear8[3]);
    println!(
        "  with the fitted (uncoded) parameters: diffuse {:.3}, specular {:.3} (8-bit linear)",
        s.patch_rmse_fitted.diffuse_linear8[3], s.patch_rmse_fitted.specular_linear8[3]
    );
    println!(
        "model-only rendering vs input views: RMSE {:.3} (8-bit sRGB), PSNR {:.2} dB",
        s.image_model_only.rmse8, s.image_model_only.psnr
    );
    println!(
        "wrote {} ({}x{} px) into {}",
        s.files.join(", "),
        s.width_px,
        s.height_px,
        args.dump.display()
    );
}

/// Runs `wavetex fit`.
pub fn run(args: FitArgs) -> anyhow::Result<()> {
    let file = wavetex::eval::capture_json(&args.capture);
    let capture = Capture::open_with(
        &file,
        &args
            .memory
            .read_params(&args.read, wavetex::io::parent_dir(&args.dump)),
    )
    .with_context(|| format!("opening capture {}", args.capture.display()))?;
    if !args.quiet {
        crate::cmd_capture::print_warnings(&args.capture, &capture.warnings);
    }
    wavetex::io::clean_stale_temps(&args.dump)?;
    let mut params = FitDumpParams::default();
    args.normals.apply(&mut params.build)?;
    let summary = fit_dump(&capture, &args.dump, &params)
        .with_context(|| format!("fitting {}", args.capture.display()))?;
    if args.quiet {
        return Ok(());
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_text(&summary, &args);
    }
    crate::cmd_model::print_spill_summary();
    Ok(())
}
