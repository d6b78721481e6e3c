//! Full fit on a synthetic input the size of spot-36's atlas (100 x 200 = 20,000 texels x 36 views),
//! with the default shared materials and with every texel's own fit (the difference is the
//! materials' clustering and cross-validation); then the normals refined from the highlights
//! on the fitted lobe.

use criterion::{criterion_group, criterion_main, Criterion};
use wavetex_reflectance::specular::{fit_specular, SpecObs};
use wavetex_reflectance::{
    fit, refine_from_highlights, FitParams, HighlightParams, ShadingGeometry, SpecularModel,
    SpecularSharing,
};

#[path = "../tests/common/mod.rs"]
mod common;

fn bench_fit(c: &mut Criterion) {
    let syn = common::sphere(100, 200, 36, 1, 0.005, 7);
    let input = syn.input();
    let params = FitParams::default();
    let mut g = c.benchmark_group("fit");
    g.sample_size(10);
    g.bench_function("sphere_20000x36_noise0.005", |b| {
        b.iter(|| fit(&input, &params).map(|r| r.1.fitted))
    });
    let texel = FitParams {
        specular_sharing: SpecularSharing::Texel,
        ..params
    };
    g.bench_function("sphere_20000x36_noise0.005_texel", |b| {
        b.iter(|| fit(&input, &texel).map(|r| r.1.fitted))
    });
    // The normals' search from the highlights on the shared lobe (after the fit above).
    let (fitted, report) = fit(&input, &params).expect("fit");
    let hp = HighlightParams::default();
    g.bench_function("highlight_normals_sphere_20000x36", |b| {
        b.iter(|| {
            refine_from_highlights(&input, &fitted, &report, &params, &hp).map(|r| r.1.searched)
        })
    });
    g.finish();
}

/// One texel's specular solve (36 observations along a turntable track through the lobe).
fn bench_texel_solver(c: &mut Criterion) {
    let (ks, sigma) = ([0.15, 0.12, 0.1], 0.11);
    let obs: Vec<SpecObs> = (0..36)
        .map(|i| {
            let u = (i as f64 - 17.5) * 0.087;
            let alpha2 = 0.03f64.powi(2) + u * u;
            let inv_cr = 1.0 / (0.9 - 0.01 * (i as f64 - 17.5).abs());
            let e = [3.2; 3];
            let g = (-alpha2 / (2.0 * sigma * sigma)).exp() * inv_cr;
            let wobble = 0.004 * ((i * 7919 % 13) as f64 - 6.0) / 6.0;
            SpecObs {
                alpha2,
                inv_cr,
                e,
                s: [0, 1, 2].map(|k| ks[k] * e[k] * g + wobble),
                w: 1.0,
                geo: ShadingGeometry {
                    cos_i: 0.8,
                    cos_r: 1.0 / inv_cr,
                    alpha: alpha2.sqrt(),
                    cos_d: 0.9,
                },
            }
        })
        .collect();
    let p = FitParams::default();
    c.bench_function("fit_specular_one_texel_36obs", |b| {
        b.iter(|| fit_specular(std::hint::black_box(&obs), 0.01, &p).sigma)
    });
    let p = FitParams {
        specular: SpecularModel::Ggx,
        ..FitParams::default()
    };
    c.bench_function("fit_specular_ggx_one_texel_36obs", |b| {
        b.iter(|| fit_specular(std::hint::black_box(&obs), 0.01, &p).sigma)
    });
}

criterion_group!(benches, bench_fit, bench_texel_solver);
criterion_main!(benches);
