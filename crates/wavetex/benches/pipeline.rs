//! End-to-end benchmarks: `build` of a capture (read included), decoding a model whole and on
//! demand, and rendering one 512 x 512 view from a decoded model on one core. Uses `../shared/fixtures/spot-36` when present,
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
    // The same build without the back-projection of the diffuse observations
    // (`BuildParams::back_projection` 0): what its two rounds cost.
    g.bench_function("build_end_to_end_keep2_no_back_projection", |b| {
        let params = BuildParams {
            back_projection: Some(0),
            ..BuildParams::default()
        };
        b.iter(|| {
            let cap = Capture::open(&dir).expect("open");
            build(&cap, &params, &NoProgress)
                .expect("build")
                .bytes
                .len()
        })
    });
    // The same build without the refill of unobserved texel-views (`BuildParams::fill_passes`
    // 0): what the refill's projection pass costs.
    g.bench_function("build_end_to_end_keep2_no_refill", |b| {
        let params = BuildParams {
            fill_passes: 0,
            ..BuildParams::default()
        };
        b.iter(|| {
            let cap = Capture::open(&dir).expect("open");
            build(&cap, &params, &NoProgress)
                .expect("build")
                .bytes
                .len()
        })
    });
    // The same build with no room for held images (`build --memory` below a quarter of the
    // images): each view is decoded where it is used, three times in all.
    g.bench_function("build_end_to_end_keep2_images_where_used", |b| {
        let read = wavetex_capture::ReadParams {
            max_held_image_bytes: 0,
            ..wavetex_capture::ReadParams::default()
        };
        b.iter(|| {
            let cap = Capture::open_with(&dir, &read).expect("open");
            build(&cap, &BuildParams::default(), &NoProgress)
                .expect("build")
                .bytes
                .len()
        })
    });
    let cap = Capture::open(&dir).expect("open");
    let built = build(&cap, &BuildParams::default(), &NoProgress).expect("build");
    let model = Model::from_bytes(&built.bytes).expect("decode");
    // The residual's surface encode alone, with and without the refill of unobserved
    // texel-views (one projection pass: one inverse and one forward transform more).
    {
        let filled = wavetex::table1::coded_residual(&cap, &built);
        let refs: Vec<_> = filled.iter().collect();
        let sw = wavetex::table1::model_surface_weights(&model);
        let reach = BuildParams::default().fill_reach;
        let kept = wavetex::table1::coded_kept(&cap, &built, reach);
        for passes in [0usize, 1] {
            let params = wavetex::surface::SurfaceParams {
                fill_passes: passes,
                ..wavetex::surface::SurfaceParams::default()
            };
            g.bench_function(format!("residual_surface_encode_fill{passes}"), |b| {
                b.iter(|| {
                    wavetex::surface::encode_surface_observed(
                        &model.atlas,
                        &refs,
                        &sw,
                        Some(&kept),
                        &params,
                    )
                    .expect("encode")
                    .0
                    .len()
                })
            });
        }
    }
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
    // The viewer's frames (`Model::render_interactive`): visibility buffer, one lookup per
    // pixel and triangle, back faces skipped when the mesh is closed; shadow maps of 512 (the
    // exact renders' case above) and 1024 (the viewer's default).
    let closed = model.mesh.is_closed_outward();
    for shadow in [512u32, 1024] {
        let opts = RenderOptions {
            samples_per_axis: 2,
            shadow_resolution: shadow,
            cull_back_faces: closed,
            ..RenderOptions::default()
        };
        g.bench_function(
            format!("render_512_one_core_2x2_shadow{shadow}_interactive"),
            |b| {
                b.iter(|| {
                    one.install(|| {
                        model
                            .render_interactive(&cam, &v.light, v.turntable_deg, &opts)
                            .alpha
                            .len()
                    })
                })
            },
        );
    }
    // The viewer's frames as `wavetex view` draws them (`Model::view_cached`: the captured
    // neighbours' shading kept across frames), 2 x 2, shadow maps of 1024, at a turntable angle
    // between two captured views (5 degrees past view 0, the light turned with the camera) and
    // with the light moved by 30 degrees; the cache is warm, as in a drag.
    let tt = wavetex_render::Turntable::estimate(&model.conditions, &cam, &model.center());
    let opts = RenderOptions {
        samples_per_axis: 2,
        shadow_resolution: 1024,
        cull_back_faces: closed,
        ..RenderOptions::default()
    };
    let novel_cam = tt.orbit_camera(&cam, 5.0);
    let novel_light = tt.orbit_light(&v.light, 5.0);
    let (laz, lel) = tt.light_angles(&novel_light, &novel_cam.center());
    let moved_light = tt.light_at(
        &novel_light,
        tt.azimuth(&novel_cam.center()),
        laz + 30.0,
        lel,
    );
    let deg = v.turntable_deg.map(|d| d + 5.0);
    let cache = wavetex::model::CapturedShading::new();
    for (name, light) in [("novel", novel_light), ("moved_light", moved_light)] {
        g.bench_function(format!("viewer_frame_512_one_core_2x2_{name}"), |b| {
            b.iter(|| {
                one.install(|| {
                    model
                        .view_cached(&cache)
                        .render_interactive(&novel_cam, &light, deg, &opts)
                        .alpha
                        .len()
                })
            })
        });
    }
    // Timing splits of the 2 x 2 case: shadow test, model shading, rasterization, splat.
    let opts = RenderOptions {
        samples_per_axis: 2,
        shadow_resolution: 512,
        ..RenderOptions::default()
    };
    let cond = wavetex_render::Condition {
        camera_center: cam.center(),
        light: v.light,
        turntable_deg: v.turntable_deg,
    };
    // The decode of `render` and `view`: the residual's coefficients alone, each view
    // reconstructed when a frame needs it, against the whole decode (every texel-view).
    g.bench_function("decode_whole", |b| {
        b.iter(|| {
            Model::from_bytes(&built.bytes)
                .expect("decode")
                .residual
                .len()
        })
    });
    let on_demand = wavetex::model::DecodeParams::on_demand(wavetex::Limits::default());
    g.bench_function("decode_on_demand", |b| {
        b.iter(|| {
            Model::from_bytes_params(&built.bytes, &on_demand)
                .expect("decode")
                .file_bytes
        })
    });
    let lazy = Model::from_bytes_params(&built.bytes, &on_demand).expect("decode");
    // A frame between two captured views, its two views reconstructed (kept views dropped
    // first), and the same frame with them kept (an orbit's next frame).
    let (a, c) = (cap.views[0].camera.center(), cap.views[1].camera.center());
    let between = wavetex_geometry::Camera::look_at(
        512,
        512,
        cam.fx,
        nalgebra::Point3::from((a.coords + c.coords) / 2.0),
        model.center(),
        nalgebra::Vector3::y(),
    );
    g.bench_function("render_512_one_core_2x2_on_demand_novel_cold", |b| {
        b.iter(|| {
            one.install(|| {
                lazy.coded_residual().expect("on demand").forget_views();
                lazy.render(&between, &v.light, None, &opts).alpha.len()
            })
        })
    });
    g.bench_function("render_512_one_core_2x2_on_demand_novel_kept", |b| {
        b.iter(|| one.install(|| lazy.render(&between, &v.light, None, &opts).alpha.len()))
    });
    // Eight frames turning from captured view 0 to view 1 (an orbit's step), kept views dropped
    // first: on demand, the two views are reconstructed once and extended frame by frame.
    let sweep: Vec<wavetex_geometry::Camera> = (0..8)
        .map(|i| {
            let f = f64::from(i) / 8.0;
            wavetex_geometry::Camera::look_at(
                512,
                512,
                cam.fx,
                nalgebra::Point3::from(a.coords * (1.0 - f) + c.coords * f),
                model.center(),
                nalgebra::Vector3::y(),
            )
        })
        .collect();
    for (name, m) in [
        ("render_512_one_core_2x2_on_demand_8_frames", &lazy),
        ("render_512_one_core_2x2_whole_8_frames", &model),
    ] {
        g.bench_function(name, |b| {
            b.iter(|| {
                one.install(|| {
                    if let Some(r) = m.coded_residual() {
                        r.forget_views();
                    }
                    sweep
                        .iter()
                        .map(|k| m.render(k, &v.light, None, &opts).alpha.len())
                        .sum::<usize>()
                })
            })
        });
    }
    g.bench_function("render_512_one_core_2x2_whole_novel", |b| {
        b.iter(|| one.install(|| model.render(&between, &v.light, None, &opts).alpha.len()))
    });
    g.bench_function("split_512_2x2_lit_mask_shadow512", |b| {
        b.iter(|| one.install(|| model.lit_mask(&v.light, 512).len()))
    });
    let lit = model.lit_mask(&v.light, 512);
    g.bench_function("split_512_2x2_model_texels", |b| {
        b.iter(|| {
            one.install(|| {
                wavetex::model::model_texels(&model.atlas, &model.params, &cond, &lit)
                    .0
                    .len()
            })
        })
    });
    g.bench_function("split_512_2x2_texel_values", |b| {
        b.iter(|| one.install(|| model.texel_values(&cond, &opts).len()))
    });
    let raster_params = wavetex_geometry::RasterParams {
        samples_per_axis: 2,
        ..wavetex_geometry::RasterParams::default()
    };
    g.bench_function("split_512_2x2_rasterize", |b| {
        b.iter(|| {
            one.install(|| {
                wavetex_geometry::rasterize(&model.mesh, &cam, &raster_params)
                    .triangles()
                    .len()
            })
        })
    });
    let raster = wavetex_geometry::rasterize(&model.mesh, &cam, &raster_params);
    let texels = model.texel_values(&cond, &opts);
    g.bench_function("split_512_2x2_texels_to_pixels", |b| {
        b.iter(|| {
            one.install(|| {
                wavetex_geometry::texels_to_pixels(&model.atlas, &raster, &texels)
                    .1
                    .len()
            })
        })
    });
    // What the viewer adds to a frame: the 8-bit PNG over black it serves.
    let frame = model.render(&cam, &v.light, v.turntable_deg, &opts);
    g.bench_function("viewer_png_encode_512", |b| {
        b.iter(|| {
            one.install(|| {
                wavetex::io::encode_rendered_png(&frame, false, true)
                    .map(|p| p.len())
                    .unwrap_or(0)
            })
        })
    });
    g.bench_function("viewer_png_encode_512_fast", |b| {
        b.iter(|| {
            one.install(|| {
                wavetex::io::encode_rendered_png_with(
                    &frame,
                    false,
                    true,
                    wavetex::io::PngSpeed::Fast,
                )
                .map(|p| p.len())
                .unwrap_or(0)
            })
        })
    });
    g.finish();
}

criterion_group!(pipeline, benches);
criterion_main!(pipeline);
