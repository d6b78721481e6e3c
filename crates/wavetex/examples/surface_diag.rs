//! Development diagnostic: rate-distortion of the transform layouts.
//! `cargo run --release -p wavetex --example surface_diag -- CAPTURE_DIR [keep ...]`
//!
//! Builds the capture with each layout (`LAYOUTS=patches,surface` by default) at each keep and
//! prints bytes per section and the RMSE (8-bit sRGB over the object masks, rendered over black)
//! of the input views, the held-out novel and relit views, and the model alone on the input views.
//! Environment: `PSTEPS=kd,ks,sigma` (parameter steps), `PMUL` (factor on the default steps),
//! `SMUL` (factor on the `K_s` and `sigma` steps only), `TPP` (atlas density), `GRID` (surface grid bits), `STEP` (step ratio), `RDO` (the residual's RDOQ lambda, 0 = top-k), `FILL` (passes of the refill of unobserved texel-views), `REACH` (views next to an observed one that keep the linear fill), `RDZ` (residual
//! quantizer rounding), `MB` (mesh bits), `SOLVE=iterations,lambda` (unwrapping solver),
//! `NOPRIOR` (residual against the plain unwrapping), `RSOLVE=iterations,lambda` (its re-solve), `NOFLAT` (keep weak lobes' `sigma`),
//! `NORMALS=auto|mesh|photometric|FINE_MESH` (normal source; default auto), `ALLDIR` (refine every direction),
//! `COAT` (coat index), `NPRIOR=prior,smooth` (estimate weights), `NROUNDS=rounds,irls` (estimate iterations), `NSTEP` (normal-map step), `STAGES` (print the build's stage times), `BP` (rounds of back-projection of the diffuse observations).

use rayon::prelude::*;
use wavetex::eval::{capture_targets, heldout_targets, is_relit, Target};
use wavetex::io::linear_to_srgb8;
use wavetex::{build, BuildParams, Layout, Model, NoProgress, RenderOptions};
use wavetex_capture::Capture;

fn rmse_black(model: &Model, targets: &[Target], residual: bool) -> f64 {
    if targets.is_empty() {
        return f64::NAN;
    }
    let opts = RenderOptions {
        residual,
        ..RenderOptions::default()
    };
    let (se, n) = targets
        .par_iter()
        .map(|t| {
            let r = model.render(&t.camera, &t.light, t.turntable_deg, &opts);
            let mut se = 0.0f64;
            let mut n = 0usize;
            for (p, &m) in t.mask.iter().enumerate() {
                if m {
                    for c in 0..3 {
                        let a = f64::from(linear_to_srgb8(r.rgb[p][c]));
                        let b = f64::from(linear_to_srgb8(t.image.data[p][c]));
                        se += (a - b) * (a - b);
                    }
                    n += 3;
                }
            }
            (se, n)
        })
        .reduce(|| (0.0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    (se / n.max(1) as f64).sqrt()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let dir = std::path::PathBuf::from(&args[1]);
    let keeps: Vec<f64> = args[2..].iter().filter_map(|s| s.parse().ok()).collect();
    let layouts: Vec<Layout> = std::env::var("LAYOUTS")
        .unwrap_or_else(|_| "patches,surface".into())
        .split(',')
        .map(|s| match s {
            "patches" => Layout::Patches,
            _ => Layout::Surface,
        })
        .collect();
    let cap = Capture::open(&dir).expect("open");
    let targets = capture_targets(&cap).expect("targets");
    let held = heldout_targets(&dir.join("heldout.json"), &cap).unwrap_or_default();
    let (relit, novel): (Vec<_>, Vec<_>) = held.into_iter().partition(|t| is_relit(t, &cap));
    eprintln!("auto mesh bits {}", wavetex::build::auto_mesh_bits(&cap));
    println!("layout   keep    bytes  input  novel  relit  model | sections");
    for layout in layouts {
        for &keep in &keeps {
            let mut p = BuildParams {
                keep,
                layout,
                ..BuildParams::default()
            };
            if let Ok(v) = std::env::var("PSTEPS") {
                let x: Vec<f32> = v.split(',').map(|s| s.parse().unwrap()).collect();
                p.param_steps = Some(wavetex::sections::ParamSteps {
                    kd: x[0],
                    ks: x[1],
                    sigma: x[2],
                    specular_detail: false,
                });
            }
            if let Ok(v) = std::env::var("PMUL") {
                let k: f32 = v.parse().unwrap();
                let b = wavetex::sections::ParamSteps::for_keep(keep);
                p.param_steps = Some(wavetex::sections::ParamSteps {
                    kd: b.kd * k,
                    ks: b.ks * k,
                    sigma: b.sigma * k,
                    specular_detail: false,
                });
            }
            if let Ok(v) = std::env::var("SMUL") {
                let k: f32 = v.parse().unwrap();
                let b = p
                    .param_steps
                    .unwrap_or_else(|| wavetex::sections::ParamSteps::for_keep(keep));
                p.param_steps = Some(wavetex::sections::ParamSteps {
                    ks: b.ks * k,
                    sigma: b.sigma * k,
                    ..b
                });
            }
            if let Ok(v) = std::env::var("TPP") {
                p.texels_per_pixel = v.parse().unwrap();
            }
            if let Ok(v) = std::env::var("GRID") {
                p.surface_grid_bits = v.parse().unwrap();
            }
            if let Ok(v) = std::env::var("SOLVE") {
                let x: Vec<f32> = v.split(',').map(|s| s.parse().unwrap()).collect();
                p.unwrap_solve.iterations = x[0] as usize;
                p.unwrap_solve.lambda = x[1];
            }
            if let Ok(v) = std::env::var("RDZ") {
                p.residual_rounding = v.parse().unwrap();
            }
            if let Ok(v) = std::env::var("FILL") {
                p.fill_passes = v.parse().expect("FILL");
            }
            if let Ok(v) = std::env::var("REACH") {
                p.fill_reach = v.parse().expect("REACH");
            }
            if let Ok(v) = std::env::var("RDO") {
                p.rdo_lambda = v.parse().unwrap();
            }
            if let Ok(v) = std::env::var("RSOLVE") {
                let x: Vec<f32> = v.split(',').map(|s| s.parse().unwrap()).collect();
                p.residual_solve.iterations = x[0] as usize;
                p.residual_solve.lambda = x[1];
            }
            if let Ok(v) = std::env::var("MREFINE") {
                p.mesh_refine = match v.as_str() {
                    "none" => wavetex::MeshRefine::None,
                    "pn" => wavetex::MeshRefine::Pn,
                    _ => wavetex::MeshRefine::Auto,
                };
            }
            if std::env::var("NOPRED").is_ok() {
                p.map_prediction = false;
            }
            if std::env::var("SHARE_TEXEL").is_ok() {
                p.fit.specular_sharing = wavetex_reflectance::SpecularSharing::Texel;
            }
            if std::env::var("SHARE_TEXEL_KS").is_ok() {
                p.fit.specular_sharing = wavetex_reflectance::SpecularSharing::TexelKs;
            }
            if std::env::var("NOFLAT").is_ok() {
                p.flatten_weak_sigma = false;
            }
            if std::env::var("SRGB").is_ok() {
                p.residual_domain = wavetex::ResidualDomain::Srgb;
            }
            if let Ok(v) = std::env::var("PED") {
                p.display_pedestal = v.parse().unwrap();
            }
            if std::env::var("NOPRIOR").is_ok() {
                p.residual_prior = false;
            }
            if let Ok(v) = std::env::var("MB") {
                p.mesh_bits = Some(v.parse().unwrap());
            }
            if let Ok(v) = std::env::var("NORMALS") {
                p.normals = match v.as_str() {
                    "photometric" => wavetex::build::NormalSource::Photometric,
                    "mesh" => wavetex::build::NormalSource::Mesh,
                    "auto" => wavetex::build::NormalSource::Auto,
                    path => wavetex::build::NormalSource::Baked(path.into()),
                };
            }
            if std::env::var("ALLDIR").is_ok() {
                p.normal_estimate = wavetex::NormalParams::default();
            }
            if let Ok(v) = std::env::var("COAT") {
                p.normal_estimate.fresnel_ior = v.parse().expect("COAT");
            }
            if let Ok(v) = std::env::var("NPRIOR") {
                let x: Vec<f64> = v.split(',').map(|s| s.parse().unwrap()).collect();
                p.normal_estimate.prior_weight = x[0];
                p.normal_estimate.smooth_weight = x[1];
            }
            if let Ok(v) = std::env::var("NROUNDS") {
                let x: Vec<u32> = v.split(',').map(|s| s.parse().unwrap()).collect();
                p.normal_estimate.rounds = x[0];
                p.normal_estimate.irls_iterations = x[1];
            }
            if let Some(r) = std::env::var("BP").ok().and_then(|s| s.parse().ok()) {
                p.back_projection = Some(r);
            }
            if std::env::var("NOHL").is_ok() {
                p.highlight_normals = None;
            }
            if let Ok(v) = std::env::var("HL") {
                let x: Vec<f64> = v.split(',').map(|s| s.parse().unwrap()).collect();
                p.highlight_normals = Some(wavetex_reflectance::HighlightParams {
                    prior_deg: x[0],
                    relative_floor: x[1],
                    max_deviation_deg: x[2],
                    fill_rings: x[3] as u32,
                    min_highlights: x.get(4).map_or(1, |v| *v as usize),
                });
            }
            if let Ok(v) = std::env::var("NSTEP") {
                p.normal_step = Some(v.parse().expect("NSTEP"));
            }
            if let Ok(v) = std::env::var("STEP") {
                p.step_ratio = v.parse().unwrap();
            }
            let t = std::time::Instant::now();
            let built = build(&cap, &p, &NoProgress).expect("build");
            let secs = t.elapsed().as_secs_f64();
            let m = &built.model;
            if std::env::var("STAGES").is_ok() {
                eprintln!("stages: {:?}", built.report.seconds);
            }
            eprintln!("materials {:?}", built.report.fit.materials);
            eprintln!(
                "fit noise {:.5} {:?} diffuse residual {:?} residual step {:.5}",
                built.report.fit.noise_level,
                built.report.fit.precision,
                built.report.fit.diffuse_residual,
                built.report.residual.step
            );
            if let Some(a) = &built.report.specular_step_auto {
                eprintln!("specular step auto: {a:?}");
            }
            if let Some(a) = built.report.mesh_refine_auto {
                eprintln!("mesh refine auto: {a:?}");
            }
            if let Some(a) = built.report.normals.as_ref().and_then(|n| n.auto) {
                eprintln!("normals auto: {a:?}");
            }
            if let Some(e) = built
                .report
                .normals
                .as_ref()
                .and_then(|n| n.estimate.as_ref())
            {
                eprintln!(
                    "normals: refined {:.3}, deviation median {:.2} p90 {:.2} deg, {} rounds",
                    e.fraction_refined, e.deviation_median_deg, e.deviation_p90_deg, e.rounds
                );
            }
            println!(
                "{layout:8} {keep:5.2} {:8} {:6.3} {:6.3} {:6.3} {:6.3} | {:?} ({secs:.2}s) kept {} ({:.2} bits each) relit model {:.3}",
                built.bytes.len(),
                rmse_black(m, &targets, true),
                rmse_black(m, &novel, true),
                rmse_black(m, &relit, true),
                rmse_black(m, &targets, false),
                m.sections
                    .iter()
                    .filter(|s| s.0 != "META")
                    .map(|s| format!("{} {}", s.0, s.1))
                    .collect::<Vec<_>>(),
                built.report.residual.kept,
                8.0 * built.report.residual.bytes as f64 / built.report.residual.kept.max(1) as f64,
                rmse_black(m, &relit, false),
            );
        }
    }
}
