//! End-to-end benchmarks: `build` of a capture (read included), and rendering one 512 x 512
//! view from a decoded model on one core. Uses `../shared/fixtures/spot-36` when present,
//! otherwise a synthetic capture made on the spot (the bench says which).

use std::path::PathBuf;

use criterion::{criterion_group, criterion_main, Criterion};
use wavetex::synth::{synthesize, SynthParams};
use wavetex::{build, BuildParams, Model, NoProgress, RenderOptions};
use wavetex_capture::Capture;

fn capture_dir() -> (PathBuf, Option<tempfile::TempDir>) {
    let spot = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/fixtures/spot-36"
    ));
    if spot.join("capture.json").is_file() {
        eprintln!("benchmarking on {}", spot.display());
        return (spot, None);
    }
    eprintln!("../shared not found: benchmarking on a synthetic capture");
    let tmp = tempfile::tempdir().expect("tempdir");
    synthesize(tmp.path(), &SynthParams::default()).expect("synthesize");
    (tmp.path().to_path_buf(), Some(tmp))
}

fn benches(c: &mut Criterion) {
    let (dir, _keep) = capture_dir();
    let mut g = c.benchmark_group("pipeline");
    g.sample_size(10);
    g.bench_function("build_end_to_end_keep2", |b| {
        b.iter(|| {
            let cap = Capture::open(&dir).expect("open");
            build(&cap, &BuildParams::default(), &NoProgress)
                .expect("build")
                .bytes
                .len()
        })
    });
    let cap = Capture::open(&dir).expect("open");
    let built = build(&cap, &BuildParams::default(), &NoProgress).expect("build");
    let model = Model::from_bytes(&built.bytes).expect("decode");
    let v = &cap.views[0];
    let scale = 512.0 / f64::from(v.camera.width);
    let mut cam = v.camera;
    cam.width = 512;
    cam.height = 512;
    cam.fx *= scale;
    cam.fy *= scale;
    cam.cx = (cam.cx + 0.5) * scale - 0.5;
    cam.cy = (cam.cy + 0.5) * scale - 0.5;
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    for (name, opts) in [
        (
            "render_512_one_core_1x1_shadow512",
            RenderOptions {
                samples_per_axis: 1,
                shadow_resolution: 512,
                ..RenderOptions::default()
            },
        ),
        (
            "render_512_one_core_2x2_shadow512",
            RenderOptions {
                samples_per_axis: 2,
                shadow_resolution: 512,
                ..RenderOptions::default()
            },
        ),
        (
            "render_512_one_core_4x4_shadow1024",
            RenderOptions::default(),
        ),
    ] {
        g.bench_function(name, |b| {
            b.iter(|| {
                one.install(|| {
                    model
                        .render(&cam, &v.light, v.turntable_deg, &opts)
                        .alpha
                        .len()
                })
            })
        });
    }
    g.finish();
}

criterion_group!(pipeline, benches);
criterion_main!(pipeline);
