//! End to end on a small synthetic capture: synthesize, build, decode, render.

use wavetex::synth::{synthesize, SynthParams};
use wavetex::{build, BuildParams, NoProgress, RenderOptions};
use wavetex_capture::Capture;

fn small_capture(dir: &std::path::Path) -> Capture {
    let mut p = SynthParams::default();
    p.rig.size = 48;
    p.views = 16;
    p.rings = 10;
    synthesize(dir, &p).expect("synthesize");
    Capture::open(dir).expect("open synthetic capture")
}

#[test]
fn build_decode_render_smoke() {
    let tmp = tempfile::tempdir().unwrap();
    let cap = small_capture(tmp.path());
    for keep in [2.0, 100.0] {
        let built = build(
            &cap,
            &BuildParams {
                keep,
                ..BuildParams::default()
            },
            &NoProgress,
        )
        .expect("build");
        eprintln!(
            "keep {keep}: {} bytes, sections {:?}, kept {}",
            built.report.bytes, built.report.sections, built.report.residual.kept
        );
        let v = &cap.views[3];
        let img = built.model.render(
            &v.camera,
            &v.light,
            v.turntable_deg,
            &RenderOptions::default(),
        );
        let mut se = 0.0;
        let mut n = 0usize;
        for (p, (rgb, a)) in img.rgb.iter().zip(&img.alpha).enumerate() {
            if *a > 0.999 {
                let x = v.unfiltered.data[p];
                for c in 0..3 {
                    let d = wavetex::io::linear_to_srgb8(rgb[c]) as f64
                        - wavetex::io::linear_to_srgb8(x[c]) as f64;
                    se += d * d;
                }
                n += 3;
            }
        }
        eprintln!("  rmse8 interior view 3: {:.3}", (se / n as f64).sqrt());
    }
}
