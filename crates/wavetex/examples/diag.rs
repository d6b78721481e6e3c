//! Development diagnostics: build a capture at a few keeps and print figures.
//! `cargo run --release -p wavetex --example diag -- CAPTURE_DIR [keep ...]`
//! Prints per keep: bytes, input-view RMSE, the held-out novel and relit views (from
//! `heldout.json`, when present), with and without the residual, and the sections. Options from
//! the environment: `TPP` (atlas density), `ITERS` / `LAMBDA` (unwrap solver), `WAVELET`, `STEP`,
//! `SMOOTH`, `MESHBITS`, `PSTEPS` (kd,ks,sigma[,detail]), `SEPARATE`.

use wavetex::eval::{capture_targets, heldout_targets, is_relit, score};
use wavetex::{build, BuildParams, NoProgress, RenderOptions, ResidualMode};
use wavetex_capture::Capture;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let dir = std::path::PathBuf::from(&args[1]);
    let keeps: Vec<f64> = args[2..].iter().filter_map(|s| s.parse().ok()).collect();
    let mode = if std::env::var("SEPARATE").is_ok() {
        ResidualMode::Separate
    } else {
        ResidualMode::Unfiltered
    };
    let t = std::time::Instant::now();
    let cap = Capture::open(&dir).expect("open");
    eprintln!("open {:.2}s", t.elapsed().as_secs_f64());
    let targets = capture_targets(&cap).expect("targets");
    let held = heldout_targets(&dir.join("heldout.json"), &cap).unwrap_or_default();
    let (relit, novel): (Vec<_>, Vec<_>) = held.into_iter().partition(|t| is_relit(t, &cap));
    for keep in keeps {
        let mut p = BuildParams {
            keep,
            residual: mode,
            ..BuildParams::default()
        };
        if let Ok(v) = std::env::var("TPP") {
            p.texels_per_pixel = v.parse().unwrap();
        }
        if let Ok(v) = std::env::var("ITERS") {
            p.unwrap_solve.iterations = v.parse().unwrap();
        }
        if let Ok(v) = std::env::var("LAMBDA") {
            p.unwrap_solve.lambda = v.parse().unwrap();
        }
        if let Ok(v) = std::env::var("WAVELET") {
            p.wavelet = v;
        }
        if let Ok(v) = std::env::var("STEP") {
            p.step_ratio = v.parse().unwrap();
        }
        if let Ok(v) = std::env::var("SMOOTH") {
            p.specular_smoothing = v.parse().unwrap();
        }
        if let Ok(v) = std::env::var("MESHBITS") {
            p.mesh_bits = Some(v.parse().unwrap());
        }
        if let Ok(v) = std::env::var("PSTEPS") {
            let x: Vec<f32> = v.split(',').map(|s| s.parse().unwrap()).collect();
            p.param_steps = Some(wavetex::sections::ParamSteps {
                kd: x[0],
                ks: x[1],
                sigma: x[2],
                specular_detail: x.len() > 3,
            });
        }
        let t = std::time::Instant::now();
        let built = build(&cap, &p, &NoProgress).expect("build");
        let bt = t.elapsed().as_secs_f64();
        let (s, _) = score(&built.model, &targets, &RenderOptions::default()).expect("score");
        let (m, _) = score(
            &built.model,
            &targets,
            &RenderOptions {
                residual: false,
                ..RenderOptions::default()
            },
        )
        .expect("score");
        let rmse = |t: &[wavetex::eval::Target], residual: bool| {
            if t.is_empty() {
                return f64::NAN;
            }
            score(
                &built.model,
                t,
                &RenderOptions {
                    residual,
                    ..RenderOptions::default()
                },
            )
            .expect("score")
            .0
            .rmse8
        };
        println!(
            "  held out: novel {:.3} relit {:.3}  model-only novel {:.3} relit {:.3}",
            rmse(&novel, true),
            rmse(&relit, true),
            rmse(&novel, false),
            rmse(&relit, false)
        );
        println!("keep {keep:>6}: {:>7} B  rmse8 {:.3}  model-only {:.3}  texels {}  kept {}  bpc {:.2}  build {:.1}s  {:?}",
            built.report.bytes, s.rmse8, m.rmse8, built.report.texels, built.report.residual.kept, built.report.bits_per_coefficient, bt, built.report.sections);
        eprintln!("  stages {:?}", built.report.seconds);
        eprintln!(
            "  fit {}",
            serde_json::to_string(&built.report.fit).unwrap()
        );
    }
}
