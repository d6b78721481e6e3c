//! Recovery of known parameters from synthetic captures rendered with exactly the crate's models.

mod common;

use wavetex_reflectance::{
    fit, ggx_geom, model_rmse, rmse, shade_texels, FitInput, FitParams, Parameters,
    ShadingGeometry, SpecularSharing, TexelGraph, TexelStatus,
};

/// The per-texel fit (the paper's): what recovers a texel's own parameters.
fn texel_params() -> FitParams {
    FitParams {
        specular_sharing: SpecularSharing::Texel,
        ..FitParams::default()
    }
}

struct Errors {
    fitted: usize,
    interpolated: usize,
    kd_max: f64,
    kd_median: f64,
    ks_max: f64,
    ks_median: f64,
    sigma_max: f64,
    sigma_median: f64,
    interp_sigma_median: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

fn errors(syn: &common::Synthetic, p: &Parameters) -> Errors {
    let (mut kd, mut ks, mut sg, mut isg) = (vec![], vec![], vec![], vec![]);
    for t in 0..syn.positions.len() {
        let st = p.status[t];
        if st != TexelStatus::Unobserved {
            let e = (0..3)
                .map(|c| rel(p.kd[t][c] as f64, syn.kd[t][c]))
                .fold(0.0, f64::max);
            kd.push(e);
        }
        if st == TexelStatus::Fitted {
            let e = (0..3)
                .map(|c| rel(p.ks[t][c] as f64, syn.ks[t][c]))
                .fold(0.0, f64::max);
            ks.push(e);
            sg.push(rel(p.sigma[t] as f64, syn.sigma[t]));
        }
        if st == TexelStatus::Interpolated {
            isg.push(rel(p.sigma[t] as f64, syn.sigma[t]));
        }
    }
    Errors {
        fitted: ks.len(),
        interpolated: isg.len(),
        kd_max: kd.iter().copied().fold(0.0, f64::max),
        kd_median: median(kd),
        ks_max: ks.iter().copied().fold(0.0, f64::max),
        ks_median: median(ks),
        sigma_max: sg.iter().copied().fold(0.0, f64::max),
        sigma_median: median(sg),
        interp_sigma_median: median(isg),
    }
}

#[test]
fn exact_data_recovers_parameters() {
    let syn = common::sphere(30, 60, 36, 2, 0.0, 1);
    let (p, report) = fit(&syn.input(), &texel_params()).unwrap();
    let e = errors(&syn, &p);
    println!("{}", serde_json::to_string(&report).unwrap());
    let n = syn.positions.len();
    assert_eq!(
        report.fitted + report.interpolated + report.diffuse_only + report.unobserved,
        n
    );
    assert!(e.fitted * 10 >= n, "only {} of {n} texels fitted", e.fitted);
    assert!(e.kd_max < 0.01, "K_d max rel error {}", e.kd_max);
    assert!(e.ks_max < 0.05, "K_s max rel error {}", e.ks_max);
    assert!(e.sigma_max < 0.05, "sigma max rel error {}", e.sigma_max);
    // sigma varies only with longitude, so interpolation across latitude is nearly exact.
    assert!(e.interp_sigma_median < 0.05, "{}", e.interp_sigma_median);
    let rm = model_rmse(&syn.input(), &p).unwrap();
    println!("model rmse (all observations): {rm:?}");
    // Over the observations of texels with their own fit the model reproduces the data.
    let (rd, rs) = fitted_rmse(&syn, &p, 0);
    println!("fitted texels: diffuse rmse {rd:?} specular rmse {rs:?}");
    assert!(rd[3] < 1e-5 && rs[3] < 1e-5, "{rd:?} {rs:?}");
}

#[test]
fn cast_shadows_are_excluded() {
    // The occluder darkens some observations; counting them would bias K_d low.
    let mut syn = common::sphere(24, 48, 24, 2, 0.0, 2);
    let shadowed = syn.lit.iter().filter(|l| !**l).count();
    assert!(shadowed > 0, "the occluder casts no shadow");
    let (p, _) = fit(&syn.input(), &FitParams::default()).unwrap();
    let e = errors(&syn, &p);
    assert!(e.kd_max < 0.01, "K_d max rel error {}", e.kd_max);
    // Now pretend everything is lit: the fit must be affected (so the test can fail).
    syn.lit.iter_mut().for_each(|l| *l = true);
    let (p2, _) = fit(&syn.input(), &FitParams::default()).unwrap();
    assert!(errors(&syn, &p2).kd_max > 0.01);
}

#[test]
fn noise_degrades_gracefully() {
    println!("noise_std  fitted  interp  Kd_med   Kd_max   Ks_med   Ks_max   sig_med  sig_max");
    let mut prev_ks_med = 0.0;
    for (k, &noise) in [0.0, 0.002, 0.005, 0.01, 0.02].iter().enumerate() {
        let syn = common::sphere(30, 60, 36, 2, noise, 10 + k as u64);
        let (p, report) = fit(&syn.input(), &texel_params()).unwrap();
        let e = errors(&syn, &p);
        println!(
            "{noise:<9}  {:>6}  {:>6}  {:.5}  {:.5}  {:.5}  {:.5}  {:.5}  {:.5}  (noise est {:.5})",
            e.fitted,
            e.interpolated,
            e.kd_median,
            e.kd_max,
            e.ks_median,
            e.ks_max,
            e.sigma_median,
            e.sigma_max,
            report.noise_level
        );
        println!("  {}", serde_json::to_string(&report.lm).unwrap());
        assert!(e.fitted > 0);
        // Specular peaks are ~0.4, diffuse values ~0.7: up to noise 0.005 (about 1% of the
        // specular peak) the median errors stay within the noise-free tolerances.
        if noise <= 0.005 {
            assert!(
                e.kd_median < 0.01,
                "noise {noise}: Kd median {}",
                e.kd_median
            );
            assert!(
                e.ks_median < 0.05,
                "noise {noise}: Ks median {}",
                e.ks_median
            );
            assert!(
                e.sigma_median < 0.05,
                "noise {noise}: sigma median {}",
                e.sigma_median
            );
        }
        assert!(
            e.ks_median >= prev_ks_med * 0.5,
            "error should not shrink sharply with noise"
        );
        prev_ks_med = e.ks_median;
        if noise > 0.0 {
            // The MAD estimate finds the injected noise level.
            assert!(
                // of the channel mean: sigma / sqrt(3)
                rel(report.noise_level, noise / 3f64.sqrt()) < 0.2,
                "noise estimate {} vs {noise}",
                report.noise_level
            );
        }
    }
}

#[test]
fn deterministic_across_thread_counts() {
    let syn = common::sphere(20, 40, 18, 2, 0.01, 3);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| fit(&syn.input(), &FitParams::default()).unwrap())
    };
    let (p1, r1) = run(1);
    let (p4, r4) = run(4);
    assert_eq!(p1, p4);
    assert_eq!(r1, r4);
}

/// Two coatings over a checker of 4 x 6 cells: a glossy one and a broad, weak one.
const GLOSSY: ([f64; 3], f64) = ([0.30, 0.28, 0.26], 0.06);
const BROAD: ([f64; 3], f64) = ([0.08, 0.08, 0.08], 0.20);

fn two_coats(lat: f64, lon: f64) -> ([f64; 3], f64) {
    let cu = (lon / std::f64::consts::PI * 3.0).floor() as i64;
    let cv = ((lat + 1.3) / 2.6 * 4.0).floor() as i64;
    if (cu + cv).rem_euclid(2) == 1 {
        GLOSSY
    } else {
        BROAD
    }
}

/// How far `(ks, sigma)` is from `truth`: the larger relative error of `K_s` (any channel) and
/// `sigma`.
fn coat_error(ks: &[f64; 3], sigma: f64, truth: &([f64; 3], f64)) -> f64 {
    let k = (0..3).map(|c| rel(ks[c], truth.0[c])).fold(0.0, f64::max);
    k.max(rel(sigma, truth.1))
}

/// An object of two specular materials gives two materials with the true lobes (3%), and every
/// fitted texel takes its own coat's (98%).
#[test]
fn two_materials_are_found_and_recovered() {
    let syn = common::sphere_with(30, 60, 36, 2, 0.002, 21, two_coats);
    let (p, report) = fit(&syn.input(), &FitParams::default()).unwrap();
    let m = report.materials.as_ref().expect("materials report");
    println!("{}", serde_json::to_string(m).unwrap());
    assert_eq!(m.materials.len(), 2, "{m:?}");
    for truth in [GLOSSY, BROAD] {
        let best = m
            .materials
            .iter()
            .map(|x| coat_error(&x.ks, x.sigma, &truth))
            .fold(f64::INFINITY, f64::min);
        assert!(best < 0.03, "no material within 3% of {truth:?}: {m:?}");
    }
    let (mut right, mut fitted) = (0usize, 0usize);
    for t in 0..syn.positions.len() {
        if p.status[t] != TexelStatus::Fitted {
            continue;
        }
        fitted += 1;
        let ks = p.ks[t].map(|x| x as f64);
        let truth = (syn.ks[t], syn.sigma[t]);
        if coat_error(&ks, p.sigma[t] as f64, &truth) < 0.03 {
            right += 1;
        }
    }
    assert!(fitted > 200, "{fitted} fitted texels");
    assert!(
        right * 100 >= fitted * 98,
        "{right} of {fitted} texels took their own coat"
    );
}

/// One material stays one: with noise, and also when the lobe fitted (Torrance–Sparrow) is not
/// the material's (GGX), where each texel's own fit trades `K_s` against `sigma` by the angles
/// it saw.
#[test]
fn one_material_stays_one_even_with_the_wrong_lobe() {
    let coat = |_: f64, _: f64| ([0.15, 0.12, 0.10], 0.11);
    let syn = common::sphere_with(30, 60, 36, 2, 0.005, 22, coat);
    let (_, report) = fit(&syn.input(), &FitParams::default()).unwrap();
    let m = report.materials.as_ref().expect("materials report");
    assert_eq!(m.materials.len(), 1, "{m:?}");
    let x = &m.materials[0];
    assert!(coat_error(&x.ks, x.sigma, &coat(0.0, 0.0)) < 0.03, "{m:?}");

    let mut ggx = common::sphere_with(30, 60, 36, 2, 0.0, 23, coat);
    let n = ggx.positions.len();
    for (v, view) in ggx.views.iter().enumerate() {
        for t in 0..n {
            let idx = v * n + t;
            if ggx.weight[idx] == 0.0 || !ggx.lit[idx] {
                continue;
            }
            let (g, e) = ShadingGeometry::at(
                &ggx.positions[t],
                &ggx.normals[t],
                &view.camera_center,
                &view.light,
            )
            .unwrap();
            // GGX roughness 0.15 with the peak of the coat's Torrance–Sparrow lobe.
            let s = ggx_geom(
                [0.15 * 0.15 * 0.9, 0.12 * 0.15 * 0.9, 0.10 * 0.15 * 0.9],
                0.15,
                e,
                &g,
            );
            ggx.specular[idx] = s.map(|x| x as f32);
        }
    }
    let (_, own) = fit(&ggx.input(), &texel_params()).unwrap();
    let (_, shared) = fit(&ggx.input(), &FitParams::default()).unwrap();
    let m = shared.materials.as_ref().expect("materials report");
    println!(
        "GGX data: {m:?}; own fits' specular residual {:?}",
        own.specular_residual
    );
    assert_eq!(m.materials.len(), 1, "{m:?}");
}

/// The first `views` views of `syn` as a fit input (the arrays are view-major).
fn first_views(syn: &common::Synthetic, views: usize) -> FitInput<'_> {
    let m = views * syn.positions.len();
    FitInput {
        positions: &syn.positions,
        normals: &syn.normals,
        views: &syn.views[..views],
        diffuse: &syn.diffuse[..m],
        specular: &syn.specular[..m],
        weight: &syn.weight[..m],
        lit: &syn.lit[..m],
        graph: TexelGraph {
            offsets: &syn.offsets,
            neighbors: &syn.neighbors,
        },
    }
}

/// Diffuse and specular RMSE (per channel and overall) of `p` over views `from..` of `syn`, over
/// the texels fitted from their own observations (the others take their neighbours' values).
fn fitted_rmse(syn: &common::Synthetic, p: &Parameters, from: usize) -> ([f64; 4], [f64; 4]) {
    let n = syn.positions.len();
    let mut pd = vec![[0f32; 3]; syn.diffuse.len()];
    let mut ps = pd.clone();
    let mut w = syn.weight.clone();
    for (v, view) in syn.views.iter().enumerate() {
        let r = v * n..(v + 1) * n;
        if v < from {
            w[r].iter_mut().for_each(|x| *x = 0.0);
            continue;
        }
        for t in 0..n {
            if p.status[t] != TexelStatus::Fitted {
                w[v * n + t] = 0.0;
            }
        }
        shade_texels(
            &syn.positions,
            &syn.normals,
            p,
            view,
            &syn.lit[r.clone()],
            &mut pd[r.clone()],
            &mut ps[r],
        )
        .unwrap();
    }
    (
        rmse(&pd, &syn.diffuse, &w).unwrap(),
        rmse(&ps, &syn.specular, &w).unwrap(),
    )
}

/// Relighting: fitted to two turns of views with the light at two offsets from the camera, the
/// shared materials predict a third turn lit from another offset better than the texels' own
/// fits (noise 0.01, a few percent of the highlights' peak; scored against the noiseless views).
#[test]
fn shared_materials_predict_a_moved_light_better() {
    let syn = common::sphere_with(30, 60, 36, 3, 0.01, 24, two_coats);
    let input = first_views(&syn, 72);
    let (own, _) = fit(&input, &texel_params()).unwrap();
    let (shared, report) = fit(&input, &FitParams::default()).unwrap();
    // Scored against the same views without noise.
    let clean = common::sphere_with(30, 60, 36, 3, 0.0, 24, two_coats);
    let (e_own, e_shared) = (
        fitted_rmse(&clean, &own, 72).1[3],
        fitted_rmse(&clean, &shared, 72).1[3],
    );
    println!(
        "relit specular RMSE: own fits {e_own:.5}, shared {e_shared:.5}; {:?}",
        report.materials
    );
    assert!(e_shared < 0.5 * e_own, "own {e_own}, shared {e_shared}");
}

/// `SpecularSharing::TexelKs`: one lobe width, `K_s` varying over the surface (30% with
/// longitude) kept per texel: within 5% (median 1%) on the fitted texels, and closer than the
/// few `K_s` values of `Materials` (which splits the variation into materials; measured max
/// errors 0.0004 against 0.041).
#[test]
fn texel_ks_keeps_a_varying_ks_on_the_shared_lobe_width() {
    let coat = |_: f64, lon: f64| {
        let k = 0.15 * (1.0 + 0.3 * (3.0 * lon).sin());
        ([k, 0.8 * k, 0.7 * k], 0.11)
    };
    let syn = common::sphere_with(30, 60, 36, 2, 0.0, 25, coat);
    let ks_errors = |p: &Parameters| {
        let mut e: Vec<f64> = (0..syn.positions.len())
            .filter(|&t| p.status[t] == TexelStatus::Fitted)
            .map(|t| {
                (0..3)
                    .map(|c| rel(p.ks[t][c] as f64, syn.ks[t][c]))
                    .fold(0.0, f64::max)
            })
            .collect();
        e.sort_by(f64::total_cmp);
        (e[e.len() / 2], e[e.len() - 1])
    };
    let params = FitParams {
        specular_sharing: SpecularSharing::TexelKs,
        ..FitParams::default()
    };
    let (own, report) = fit(&syn.input(), &params).unwrap();
    let m = report.materials.as_ref().expect("materials report");
    assert!(m.texel_ks, "{m:?}");
    for x in &m.materials {
        assert!(rel(x.sigma, 0.11) < 0.03, "{m:?}");
    }
    println!("{m:?}");
    let (shared, _) = fit(&syn.input(), &FitParams::default()).unwrap();
    let (own_med, own_max) = ks_errors(&own);
    let (shared_med, shared_max) = ks_errors(&shared);
    println!("K_s error: texel K_s median {own_med:.4} max {own_max:.4}; shared median {shared_med:.4} max {shared_max:.4}");
    assert!(own_med < 0.01 && own_max < 0.05, "{own_med} {own_max}");
    assert!(own_max < 0.5 * shared_max, "{own_max} against {shared_max}");
}
