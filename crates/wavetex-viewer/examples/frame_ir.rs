//! Diagnostic: N viewer frames of a drag (1 degree apart), exact or interactive, for counting
//! instructions per frame (run under `valgrind --tool=callgrind` with two N and subtract).
//! `cargo run --release -p wavetex-viewer --example frame_ir -- MODEL.wtex N exact|interactive`
use wavetex::model::{DecodeParams, Model};
use wavetex_viewer::{Mode, Viewer, ViewerParams};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let model = Model::open_params(
        std::path::Path::new(&a[1]),
        &DecodeParams::for_rendering(wavetex::Limits::default(), usize::MAX),
    )
    .expect("model");
    let n: usize = a[2].parse().expect("N");
    let viewer = Viewer::new(
        model,
        "m".into(),
        None,
        ViewerParams {
            size: Some((512, 512)),
            shadow_resolution: 512,
            ..ViewerParams::default()
        },
    )
    .expect("viewer");
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let q0 = viewer.defaults();
    let opts = wavetex::RenderOptions {
        samples_per_axis: 2,
        shadow_resolution: 512,
        ..wavetex::RenderOptions::default()
    };
    one.install(|| {
        for i in 0..n {
            let mut q = q0;
            q.azimuth += i as f64;
            let (camera, light, deg) = viewer.condition(&q);
            let r = match a[3].as_str() {
                "exact" => viewer.model().render(&camera, &light, deg, &opts),
                _ => viewer.render(&q),
            };
            std::hint::black_box(r.alpha.len());
        }
    });
    let _ = Mode::Full;
}
