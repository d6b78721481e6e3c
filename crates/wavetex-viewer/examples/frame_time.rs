//! Diagnostic: the time of the viewer's frames on one core, for a model file: the default view,
//! then a drag (the azimuth stepped by `STEP` degrees per frame).
//!
//! `cargo run --release -p wavetex-viewer --example frame_time -- MODEL.wtex [FRAMES] [STEP]`
//!
//! Also printed: the stage split of the default view, and the interactive path against the exact
//! one (time, 8-bit RMSE over the object, coverage asserted equal). Environment: `SHADOW` (the
//! viewer's shadow map resolution, default 512), `REF_SHADOW` (the exact reference's), `RELIT`
//! (the light moved by 30 degrees in the drag), `ONDEMAND` (the residual on demand instead of
//! whole), `STAGE=vis|resolve|raster|shadow|lit` (loop one stage, for a profiler), `DRAG_ONLY` (the
//! drag alone, for a profiler).

use std::time::Instant;

use wavetex::model::{DecodeParams, Model};
use wavetex_viewer::{Viewer, ViewerParams};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .expect("usage: frame_time MODEL.wtex [FRAMES] [STEP]");
    let frames: usize = args.get(2).map_or(40, |s| s.parse().expect("frames"));
    let step: f64 = args.get(3).map_or(1.0, |s| s.parse().expect("step"));
    let model = Model::open_params(
        std::path::Path::new(path),
        &match std::env::var("ONDEMAND") {
            Ok(_) => DecodeParams::on_demand(wavetex::Limits::default()),
            Err(_) => DecodeParams::for_rendering(wavetex::Limits::default(), usize::MAX),
        },
    )
    .expect("model");
    let shadow: u32 = std::env::var("SHADOW").map_or(512, |s| s.parse().expect("SHADOW"));
    let viewer = Viewer::new(
        model,
        "m".into(),
        None,
        ViewerParams {
            size: Some((512, 512)),
            shadow_resolution: shadow,
            ..ViewerParams::default()
        },
    )
    .expect("viewer");
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let q0 = viewer.defaults();
    let mut times = Vec::new();
    one.install(|| {
        for i in 0..frames {
            let mut q = q0;
            q.azimuth += step * i as f64;
            if std::env::var("RELIT").is_ok() {
                q.light_azimuth += 30.0;
            }
            let t = Instant::now();
            let r = viewer.render(&q);
            times.push(t.elapsed().as_secs_f64() * 1e3);
            std::hint::black_box(r.alpha.len());
        }
    });
    if std::env::var("DRAG_ONLY").is_ok() {
        let mut sorted = times.clone();
        sorted.sort_by(f64::total_cmp);
        println!("{frames} frames: median {:.2} ms", sorted[sorted.len() / 2]);
        return;
    }
    // Stage split of the default view (same calls as `ModelView::render`, one strip).
    let (camera, light, deg) = viewer.condition(&q0);
    let opts = viewer.render_options(wavetex_viewer::Mode::Full);
    println!(
        "  mesh closed and outward (back faces culled): {}",
        opts.cull_back_faces
    );
    let view = viewer.model().view();
    let cond = wavetex_render::Condition {
        camera_center: camera.center(),
        light,
        turntable_deg: deg,
    };
    let rp = opts.raster_params(&camera, viewer.model().mesh.bounding_sphere());
    let atlas = &viewer.model().atlas;
    let mesh = &viewer.model().mesh;
    let reps = 20;
    one.install(|| {
        let time = |name: &str, f: &mut dyn FnMut()| {
            let t = Instant::now();
            for _ in 0..reps {
                f();
            }
            println!(
                "  {name}: {:.2} ms",
                t.elapsed().as_secs_f64() * 1e3 / reps as f64
            );
        };
        let raster = wavetex_geometry::rasterize(mesh, &camera, &rp);
        time("rasterize", &mut || {
            std::hint::black_box(wavetex_geometry::rasterize(mesh, &camera, &rp).width());
        });
        let vis = wavetex_geometry::rendered_texels(atlas, &raster);
        time("rendered_texels", &mut || {
            std::hint::black_box(wavetex_geometry::rendered_texels(atlas, &raster).len());
        });
        time("lit_mask", &mut || {
            std::hint::black_box(view.lit_mask(&light, opts.shadow_resolution).len());
        });
        let lit = view.lit_mask(&light, opts.shadow_resolution);
        let shadow_map = || {
            wavetex_geometry::ShadowMap::build(
                mesh,
                &light,
                &wavetex_geometry::ShadowParams {
                    resolution: opts.shadow_resolution,
                    ..Default::default()
                },
            )
        };
        time("shadow map build", &mut || {
            std::hint::black_box(shadow_map().resolution());
        });
        time("model_texels", &mut || {
            std::hint::black_box(
                wavetex_render::model_texels(atlas, &viewer.model().params, &cond, &lit)
                    .0
                    .len(),
            );
        });
        time("texel_values_where", &mut || {
            std::hint::black_box(view.texel_values_where(&cond, &opts, Some(&vis)).len());
        });
        let texels = view.texel_values_where(&cond, &opts, Some(&vis));
        time("texels_to_pixels", &mut || {
            std::hint::black_box(
                wavetex_geometry::texels_to_pixels(atlas, &raster, &texels)
                    .1
                    .len(),
            );
        });
        let vb = wavetex_geometry::rasterize_visibility(mesh, &camera, &rp);
        let counts = wavetex_geometry::coverage_counts(mesh, &camera, &rp);
        println!(
            "  sub-samples {}, covered {}, triangle coverings {}",
            counts.len(),
            counts.iter().filter(|&&c| c > 0).count(),
            counts.iter().map(|&c| c as u64).sum::<u64>()
        );
        if let Ok(stage) = std::env::var("STAGE") {
            let t = Instant::now();
            for _ in 0..300 {
                match stage.as_str() {
                    "vis" => {
                        std::hint::black_box(
                            wavetex_geometry::rasterize_visibility(mesh, &camera, &rp).width(),
                        );
                    }
                    "resolve" => {
                        std::hint::black_box(vb.texels_to_pixels(atlas, &texels).1.len());
                    }
                    "shadow" => {
                        std::hint::black_box(shadow_map().resolution());
                    }
                    "lit" => {
                        std::hint::black_box(
                            wavetex_render::lit_mask_where(
                                mesh,
                                atlas,
                                &light,
                                &opts.shadow_params(),
                                Some(&vis),
                            )
                            .len(),
                        );
                    }
                    "raster" => {
                        std::hint::black_box(
                            wavetex_geometry::rasterize(mesh, &camera, &rp).width(),
                        );
                    }
                    _ => panic!("STAGE"),
                }
            }
            println!(
                "  {stage}: {:.3} ms per call",
                t.elapsed().as_secs_f64() * 1e3 / 300.0
            );
            std::process::exit(0);
        }
        time("rasterize_visibility", &mut || {
            std::hint::black_box(
                wavetex_geometry::rasterize_visibility(mesh, &camera, &rp).width(),
            );
        });
        time("visibility rendered_texels", &mut || {
            std::hint::black_box(vb.rendered_texels(atlas).len());
        });
        time("visibility texels_to_pixels", &mut || {
            std::hint::black_box(vb.texels_to_pixels(atlas, &texels).1.len());
        });
        println!(
            "  texels {} visible {}",
            vis.len(),
            vis.iter().filter(|&&v| v).count()
        );
    });
    // The interactive path against the exact one: time and 8-bit sRGB RMSE over black.
    let srgb = |r: &wavetex::Rendered| -> Vec<u8> {
        r.rgb
            .iter()
            .flat_map(|c| c.map(wavetex_capture::image::linear_to_srgb8))
            .collect()
    };
    let (mut t_exact, mut t_fast, mut worst) = (Vec::new(), Vec::new(), 0.0f64);
    one.install(|| {
        for i in 0..frames {
            let mut q = q0;
            q.azimuth += step * i as f64;
            if i % 2 == 1 {
                q.light_azimuth += 30.0;
            }
            let (camera, light, deg) = viewer.condition(&q);
            let t = Instant::now();
            let a = viewer.model().render(
                &camera,
                &light,
                deg,
                &wavetex::RenderOptions {
                    cull_back_faces: false,
                    shadow_resolution: std::env::var("REF_SHADOW")
                        .map_or(opts.shadow_resolution, |s| s.parse().expect("REF_SHADOW")),
                    ..opts.clone()
                },
            );
            t_exact.push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            let b = viewer
                .model()
                .render_interactive(&camera, &light, deg, &opts);
            t_fast.push(t.elapsed().as_secs_f64() * 1e3);
            assert_eq!(a.alpha, b.alpha, "coverage");
            let (sa, sb) = (srgb(&a), srgb(&b));
            let se: f64 = sa
                .iter()
                .zip(&sb)
                .map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2))
                .sum();
            let obj = a.alpha.iter().filter(|&&v| v > 0.0).count().max(1) * 3;
            worst = worst.max((se / obj as f64).sqrt());
        }
    });
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!(
        "  render (exact) median {:.2} ms, render_interactive median {:.2} ms, worst 8-bit RMSE over the object {:.3}",
        med(&mut t_exact),
        med(&mut t_fast),
        worst
    );
    let mut s = times.clone();
    s.sort_by(f64::total_cmp);
    println!(
        "{frames} frames, step {step} deg: first {:.1} ms, median {:.1} ms, min {:.1} ms, max {:.1} ms",
        times[0],
        s[s.len() / 2],
        s[0],
        s[s.len() - 1]
    );
}
