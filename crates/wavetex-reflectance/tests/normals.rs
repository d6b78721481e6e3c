//! Recovery of a known normal field and `K_d` by [`estimate_normals`] on synthetic scenes:
//! texels on a unit sphere (the "mesh": radial normals) whose true normals carry bumps, a
//! turntable of views with a point light fixed relative to the camera, diffuse observations
//! rendered with exactly the crate's Lambertian model and the true normals, seeded noise.

mod common;

use nalgebra::{Point3, Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wavetex_geometry::Light;
use wavetex_reflectance::{
    estimate_normals, fresnel_transmission, holdout_errors, lambert, torrance_sparrow_geom, Layout,
    NormalEstimate, NormalInput, NormalParams, NormalReport, NormalStatus, NormalStop,
    ShadingGeometry, TexelGraph, ViewCondition,
};

/// Box–Muller normal deviate.
fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// Bump field and corruptions of a scene.
#[derive(Clone, Copy)]
struct SceneParams {
    n_lat: usize,
    n_lon: usize,
    n_views: usize,
    /// Height amplitude of the bumps (0 = the true normals are the mesh normals).
    bump: f64,
    /// Gaussian noise standard deviation added to every diffuse value.
    noise: f64,
    /// Specular leakage: this fraction of a Torrance–Sparrow highlight added to the diffuse.
    leak: f64,
    /// Fraction of observations replaced by outliers (x3 or 0).
    outliers: f64,
    /// Refractive index of a dielectric coat: the diffuse is scaled by the Fresnel
    /// transmissions `T(theta_i) T(theta_r)` (0 = bare Lambertian).
    coat_ior: f64,
    seed: u64,
}

impl Default for SceneParams {
    fn default() -> Self {
        Self {
            n_lat: 40,
            n_lon: 80,
            n_views: 36,
            bump: 0.04,
            noise: 0.0,
            leak: 0.0,
            outliers: 0.0,
            coat_ior: 0.0,
            seed: 1,
        }
    }
}

struct Scene {
    positions: Vec<Point3<f64>>,
    mesh_normals: Vec<Vector3<f64>>,
    true_normals: Vec<Vector3<f64>>,
    kd: Vec<[f64; 3]>,
    views: Vec<ViewCondition>,
    /// View-major `[view * n_texels + texel]`.
    diffuse: Vec<[f32; 3]>,
    weight: Vec<f32>,
    lit: Vec<bool>,
    /// Lit (true geometry, no cast shadow), observed and not grazing, per texel-view.
    usable: Vec<bool>,
    offsets: Vec<u32>,
    neighbors: Vec<u32>,
}

impl Scene {
    fn input(&self) -> NormalInput<'_> {
        NormalInput {
            positions: &self.positions,
            normals: &self.mesh_normals,
            views: &self.views,
            diffuse: &self.diffuse,
            weight: &self.weight,
            lit: &self.lit,
            layout: Layout::ViewMajor,
            graph: TexelGraph {
                offsets: &self.offsets,
                neighbors: &self.neighbors,
            },
        }
    }

    fn n(&self) -> usize {
        self.positions.len()
    }

    /// Texels with at least 10 usable observations: the "lit, observed" texels.
    fn evaluated(&self) -> Vec<usize> {
        let n = self.n();
        (0..n)
            .filter(|&t| {
                (0..self.views.len())
                    .filter(|&v| self.usable[v * n + t])
                    .count()
                    >= 10
            })
            .collect()
    }
}

/// Turntable: camera at distance 3.5 and elevation 15 degrees circling the y axis, the point
/// light 1 unit right... as `wavetex synth`'s rig: offset (-1, 1, -0.3) in the camera frame.
fn turntable(n_views: usize) -> Vec<ViewCondition> {
    (0..n_views)
        .map(|k| {
            let deg = 360.0 * k as f64 / n_views as f64;
            let el = 15f64.to_radians();
            let rot = Rotation3::from_axis_angle(&Vector3::y_axis(), deg.to_radians());
            let c = rot * Point3::new(0.0, 3.5 * el.sin(), 3.5 * el.cos());
            let f = (-c.coords).normalize();
            let r = f.cross(&Vector3::y()).normalize();
            let d = f.cross(&r);
            let light = c + r * -1.0 - d * 1.0 - f * -0.3;
            ViewCondition {
                camera_center: c,
                light: Light::Point {
                    position: light,
                    intensity: [20.0, 19.0, 21.0],
                },
            }
        })
        .collect()
}

fn scene(sp: &SceneParams) -> Scene {
    let (n_lat, n_lon) = (sp.n_lat, sp.n_lon);
    let n = n_lat * n_lon;
    let mut positions = Vec::with_capacity(n);
    let mut true_normals = Vec::with_capacity(n);
    let mut kd = Vec::with_capacity(n);
    for i in 0..n_lat {
        let lat = -1.3 + 2.6 * (i as f64 + 0.5) / n_lat as f64;
        for j in 0..n_lon {
            let lon = 2.0 * std::f64::consts::PI * j as f64 / n_lon as f64;
            let p = Point3::new(lat.cos() * lon.cos(), lat.sin(), lat.cos() * lon.sin());
            positions.push(p);
            // h = a sin(8 lon) cos(6 lat); surface gradient on the unit sphere.
            let (k1, k2) = (8.0, 6.0);
            let dh_dlon = sp.bump * k1 * (k1 * lon).cos() * (k2 * lat).cos();
            let dh_dlat = -sp.bump * k2 * (k1 * lon).sin() * (k2 * lat).sin();
            let e_lon = Vector3::new(-lon.sin(), 0.0, lon.cos());
            let e_lat = Vector3::new(-lat.sin() * lon.cos(), lat.cos(), -lat.sin() * lon.sin());
            let g = e_lat * dh_dlat + e_lon * (dh_dlon / lat.cos());
            true_normals.push((p.coords - g).normalize());
            kd.push([
                0.35 + 0.2 * (3.0 * lon).sin() * (2.0 * lat).cos(),
                0.4 + 0.15 * (5.0 * lat).cos(),
                0.25 + 0.1 * (lon + lat).sin(),
            ]);
        }
    }
    let mesh_normals: Vec<Vector3<f64>> = positions.iter().map(|p| p.coords).collect();
    let views = turntable(sp.n_views);
    let mut rng = ChaCha8Rng::seed_from_u64(sp.seed);
    let m = n * views.len();
    let mut diffuse = vec![[0.0f32; 3]; m];
    let mut weight = vec![0.0f32; m];
    let mut lit = vec![true; m];
    let mut usable = vec![false; m];
    for (v, view) in views.iter().enumerate() {
        let Light::Point { position: lp, .. } = view.light else {
            unreachable!()
        };
        for t in 0..n {
            let idx = v * n + t;
            let (gm, _) = ShadingGeometry::at(
                &positions[t],
                &mesh_normals[t],
                &view.camera_center,
                &view.light,
            )
            .unwrap();
            if gm.cos_r <= 0.0 {
                continue;
            }
            weight[idx] = 1.0;
            lit[idx] = !common::occluded(&positions[t], &lp);
            let (g, e) = ShadingGeometry::at(
                &positions[t],
                &true_normals[t],
                &view.camera_center,
                &view.light,
            )
            .unwrap();
            usable[idx] = lit[idx] && g.cos_i > 0.15 && gm.cos_r > 0.15;
            let mut d = if lit[idx] {
                lambert(kd[t], e, g.cos_i)
            } else {
                [0.0; 3]
            };
            if sp.coat_ior > 0.0 {
                let tt = fresnel_transmission(g.cos_i, sp.coat_ior)
                    * fresnel_transmission(g.cos_r, sp.coat_ior);
                d = d.map(|x| x * tt);
            }
            if sp.leak > 0.0 && lit[idx] {
                let s = torrance_sparrow_geom([0.3; 3], 0.1, e, &g);
                for c in 0..3 {
                    d[c] += sp.leak * s[c];
                }
            }
            if sp.outliers > 0.0 && rng.random::<f64>() < sp.outliers {
                let f = if rng.random::<bool>() { 3.0 } else { 0.0 };
                d = d.map(|x| x * f);
            }
            for c in 0..3 {
                let nz = if sp.noise > 0.0 {
                    sp.noise * gauss(&mut rng)
                } else {
                    0.0
                };
                diffuse[idx][c] = (d[c] + nz) as f32;
            }
        }
    }
    let mut offsets = vec![0u32];
    let mut neighbors = Vec::new();
    for i in 0..n_lat {
        for j in 0..n_lon {
            if i > 0 {
                neighbors.push(((i - 1) * n_lon + j) as u32);
            }
            if i + 1 < n_lat {
                neighbors.push(((i + 1) * n_lon + j) as u32);
            }
            neighbors.push((i * n_lon + (j + n_lon - 1) % n_lon) as u32);
            neighbors.push((i * n_lon + (j + 1) % n_lon) as u32);
            offsets.push(neighbors.len() as u32);
        }
    }
    Scene {
        positions,
        mesh_normals,
        true_normals,
        kd,
        views,
        diffuse,
        weight,
        lit,
        usable,
        offsets,
        neighbors,
    }
}

/// Every normal of `est` is the (unit) mesh normal.
fn assert_mesh_normals(est: &NormalEstimate, s: &Scene) {
    for (t, (a, b)) in est.normals.iter().zip(&s.mesh_normals).enumerate() {
        let ang = a.dot(&b.normalize()).clamp(-1.0, 1.0).acos();
        assert!(ang < 1e-7, "texel {t}: {ang} rad off the mesh normal");
    }
}

fn pct(mut v: Vec<f64>, q: f64) -> f64 {
    assert!(!v.is_empty());
    v.sort_by(f64::total_cmp);
    v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1]
}

struct Errors {
    evaluated: usize,
    refined: usize,
    angle_median_deg: f64,
    angle_p90_deg: f64,
    mesh_angle_median_deg: f64,
    kd_median: f64,
    kd_p90: f64,
}

/// Errors over the evaluated texels, whatever their status (a fallback counts with the mesh
/// normal's error).
fn errors(s: &Scene, est: &NormalEstimate) -> Errors {
    let ev = s.evaluated();
    let ang = |a: &Vector3<f64>, b: &Vector3<f64>| a.dot(b).clamp(-1.0, 1.0).acos().to_degrees();
    let angles: Vec<f64> = ev
        .iter()
        .map(|&t| ang(&est.normals[t], &s.true_normals[t]))
        .collect();
    let mesh: Vec<f64> = ev
        .iter()
        .map(|&t| ang(&s.mesh_normals[t], &s.true_normals[t]))
        .collect();
    let kd: Vec<f64> = ev
        .iter()
        .map(|&t| {
            (0..3)
                .map(|c| (est.kd[t][c] as f64 - s.kd[t][c]).abs() / s.kd[t][c])
                .fold(0.0, f64::max)
        })
        .collect();
    Errors {
        evaluated: ev.len(),
        refined: ev
            .iter()
            .filter(|&&t| est.status[t] == NormalStatus::Refined)
            .count(),
        angle_median_deg: pct(angles.clone(), 0.5),
        angle_p90_deg: pct(angles, 0.9),
        mesh_angle_median_deg: pct(mesh, 0.5),
        kd_median: pct(kd.clone(), 0.5),
        kd_p90: pct(kd, 0.9),
    }
}

fn run(s: &Scene, p: &NormalParams) -> (NormalEstimate, NormalReport, Errors) {
    let (est, rep) = estimate_normals(&s.input(), p).unwrap();
    let e = errors(s, &est);
    (est, rep, e)
}

fn assert_targets(label: &str, e: &Errors) {
    assert!(
        e.angle_median_deg < 2.0 && e.angle_p90_deg < 5.0,
        "{label}: normal error median {:.3} deg, p90 {:.3} deg",
        e.angle_median_deg,
        e.angle_p90_deg
    );
    assert!(
        e.kd_p90 < 0.02,
        "{label}: K_d rel error median {:.4}, p90 {:.4}",
        e.kd_median,
        e.kd_p90
    );
}

#[test]
fn exact_mesh_normals_are_reproduced() {
    let s = scene(&SceneParams {
        bump: 0.0,
        ..SceneParams::default()
    });
    let (est, rep, e) = run(&s, &NormalParams::default());
    println!("{}", serde_json::to_string(&rep).unwrap());
    assert!(
        e.refined * 10 >= e.evaluated * 9,
        "{} of {}",
        e.refined,
        e.evaluated
    );
    let mut worst = 0.0f64;
    let mut kd_worst = 0.0f64;
    for t in 0..s.n() {
        if est.status[t] == NormalStatus::Refined {
            worst = worst.max(
                est.normals[t]
                    .dot(&s.mesh_normals[t])
                    .clamp(-1.0, 1.0)
                    .acos(),
            );
            for c in 0..3 {
                kd_worst = kd_worst.max((est.kd[t][c] as f64 - s.kd[t][c]).abs() / s.kd[t][c]);
            }
        }
    }
    assert!(
        worst < 1e-3,
        "refined normal off the exact one by {worst} rad"
    );
    assert!(kd_worst < 1e-4, "K_d rel error {kd_worst}");
}

#[test]
fn bumps_are_recovered() {
    let s = scene(&SceneParams::default());
    let (_, rep, e) = run(&s, &NormalParams::default());
    println!("{}", serde_json::to_string(&rep).unwrap());
    println!(
        "evaluated {} refined {} | angle median {:.3} p90 {:.3} (mesh normal: median {:.2}) | Kd median {:.4} p90 {:.4}",
        e.evaluated, e.refined, e.angle_median_deg, e.angle_p90_deg, e.mesh_angle_median_deg,
        e.kd_median, e.kd_p90
    );
    // The bumps are real: the mesh normal alone misses the targets.
    assert!(e.mesh_angle_median_deg > 5.0, "{}", e.mesh_angle_median_deg);
    assert_targets("bumps", &e);
    assert!(rep.fraction_refined > 0.5, "{}", rep.fraction_refined);
}

#[test]
fn noise_table() {
    println!("noise   refined/eval  ang_med  ang_p90  Kd_med   Kd_p90   rounds  stop");
    for (k, &noise) in [0.0, 0.002, 0.005, 0.01, 0.02].iter().enumerate() {
        let s = scene(&SceneParams {
            noise,
            seed: 20 + k as u64,
            ..SceneParams::default()
        });
        let (_, rep, e) = run(&s, &NormalParams::default());
        println!(
            "{noise:<6}  {:>5}/{:<5}   {:>7.3}  {:>7.3}  {:.5}  {:.5}  {:>6}  {:?}",
            e.refined,
            e.evaluated,
            e.angle_median_deg,
            e.angle_p90_deg,
            e.kd_median,
            e.kd_p90,
            rep.rounds,
            rep.stop.unwrap()
        );
        // Diffuse values are about 0.3-0.8: up to noise 0.005 (about 1%) the targets hold.
        if noise <= 0.005 {
            assert_targets(&format!("noise {noise}"), &e);
        }
        assert!(e.angle_median_deg < e.mesh_angle_median_deg);
    }
}

#[test]
fn robust_to_specular_leakage_and_outliers() {
    let s = scene(&SceneParams {
        leak: 0.1,
        outliers: 0.05,
        noise: 0.002,
        seed: 7,
        ..SceneParams::default()
    });
    let (_, _, e) = run(&s, &NormalParams::default());
    println!(
        "robust: angle median {:.3} p90 {:.3} Kd median {:.4} p90 {:.4}",
        e.angle_median_deg, e.angle_p90_deg, e.kd_median, e.kd_p90
    );
    assert_targets("leak + outliers", &e);
    // Without the robust weights and the trimming the same data misses (the test can fail).
    let plain = NormalParams {
        cauchy_k: 1e12,
        trim_bright: 0.0,
        trim_dark: 0.0,
        ..NormalParams::default()
    };
    let (_, _, e2) = run(&s, &plain);
    println!(
        "plain least squares: angle median {:.3} p90 {:.3} Kd median {:.4} p90 {:.4}",
        e2.angle_median_deg, e2.angle_p90_deg, e2.kd_median, e2.kd_p90
    );
    assert!(e2.angle_p90_deg > e.angle_p90_deg * 1.5);
}

#[test]
fn cast_shadows_use_the_lit_mask() {
    let mut s = scene(&SceneParams::default());
    let shadowed = s
        .lit
        .iter()
        .zip(&s.weight)
        .filter(|(l, w)| !**l && **w > 0.0)
        .count();
    assert!(shadowed > 0, "the occluder casts no shadow");
    let (_, _, e) = run(&s, &NormalParams::default());
    // Dropping the mask: the darkened observations now count (the trimming absorbs part).
    s.lit.iter_mut().for_each(|l| *l = true);
    let no_trim = NormalParams {
        trim_dark: 0.0,
        trim_bright: 0.0,
        cauchy_k: 1e12,
        ..NormalParams::default()
    };
    let (_, _, e2) = run(&s, &no_trim);
    println!(
        "with mask p90 {:.3} deg, without mask and robustness p90 {:.3} deg",
        e.angle_p90_deg, e2.angle_p90_deg
    );
    assert!(e2.angle_p90_deg > e.angle_p90_deg);
}

#[test]
fn texel_major_layout_gives_the_same_result() {
    let s = scene(&SceneParams {
        n_lat: 16,
        n_lon: 32,
        noise: 0.003,
        ..SceneParams::default()
    });
    let (n, nv) = (s.n(), s.views.len());
    let tm = |x: &[[f32; 3]]| -> Vec<[f32; 3]> {
        (0..n * nv).map(|i| x[(i % nv) * n + i / nv]).collect()
    };
    let diffuse = tm(&s.diffuse);
    let weight: Vec<f32> = (0..n * nv)
        .map(|i| s.weight[(i % nv) * n + i / nv])
        .collect();
    let lit: Vec<bool> = (0..n * nv).map(|i| s.lit[(i % nv) * n + i / nv]).collect();
    let inp = NormalInput {
        diffuse: &diffuse,
        weight: &weight,
        lit: &lit,
        layout: Layout::TexelMajor,
        ..s.input()
    };
    let p = NormalParams::default();
    let a = estimate_normals(&s.input(), &p).unwrap();
    let b = estimate_normals(&inp, &p).unwrap();
    assert_eq!(a, b);
}

#[test]
fn deterministic_across_thread_counts() {
    let s = scene(&SceneParams {
        n_lat: 20,
        n_lon: 40,
        noise: 0.01,
        seed: 3,
        ..SceneParams::default()
    });
    let go = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| estimate_normals(&s.input(), &NormalParams::default()).unwrap())
    };
    assert_eq!(go(1), go(4));
}

#[test]
fn smoothness_helps_under_noise() {
    let s = scene(&SceneParams {
        noise: 0.02,
        seed: 5,
        ..SceneParams::default()
    });
    let (_, r1, e1) = run(&s, &NormalParams::default());
    let (_, r0, e0) = run(
        &s,
        &NormalParams {
            smooth_weight: 0.0,
            ..NormalParams::default()
        },
    );
    println!(
        "noise 0.02: smoothing median {:.3} p90 {:.3} ({} rounds) | none median {:.3} p90 {:.3} ({} rounds)",
        e1.angle_median_deg, e1.angle_p90_deg, r1.rounds, e0.angle_median_deg, e0.angle_p90_deg, r0.rounds
    );
    assert_eq!(r0.rounds, 1);
    assert!(e1.angle_median_deg < e0.angle_median_deg);
}

#[test]
fn one_view_falls_back_to_the_mesh_normal() {
    let mut s = scene(&SceneParams {
        n_lat: 12,
        n_lon: 24,
        n_views: 1,
        ..SceneParams::default()
    });
    s.views.truncate(1);
    let (est, rep) = estimate_normals(&s.input(), &NormalParams::default()).unwrap();
    assert_eq!(rep.refined, 0);
    assert_eq!(rep.stop, Some(NormalStop::NothingRefined));
    assert_mesh_normals(&est, &s);
    assert!(rep.too_few > 0 && rep.too_few + rep.unobserved == s.n());
    // K_d still fitted with the mesh normal where the view saw the texel.
    assert!(est.kd.iter().flatten().all(|k| k.is_finite() && *k >= 0.0));
    assert!(est.kd.iter().any(|k| k[0] > 0.0));
}

#[test]
fn all_shadowed_is_unobserved() {
    let mut s = scene(&SceneParams {
        n_lat: 12,
        n_lon: 24,
        ..SceneParams::default()
    });
    s.lit.iter_mut().for_each(|l| *l = false);
    let (est, rep) = estimate_normals(&s.input(), &NormalParams::default()).unwrap();
    assert_eq!(rep.unobserved, s.n());
    assert_eq!((rep.refined, rep.fraction_refined), (0, 0.0));
    assert_mesh_normals(&est, &s);
    assert!(est.kd.iter().all(|k| *k == [0.0; 3]));
}

#[test]
fn one_light_direction_is_ill_conditioned() {
    // All views lit from the same distant direction: N . L is known, N is not.
    let mut s = scene(&SceneParams {
        n_lat: 12,
        n_lon: 24,
        bump: 0.0,
        ..SceneParams::default()
    });
    let dir = nalgebra::Unit::new_normalize(Vector3::new(0.2, 0.5, 1.0));
    let n = s.n();
    for (v, view) in s.views.iter_mut().enumerate() {
        view.light = Light::Directional {
            direction: dir,
            intensity: [1.0; 3],
        };
        for t in 0..n {
            let c = s.mesh_normals[t].dot(&dir).max(0.0);
            s.diffuse[v * n + t] = s.kd[t].map(|k| (k * c) as f32);
            s.lit[v * n + t] = true;
        }
    }
    let (est, rep) = estimate_normals(&s.input(), &NormalParams::default()).unwrap();
    assert_eq!(rep.refined, 0);
    assert!(rep.ill_conditioned > 0, "{rep:?}");
    assert_mesh_normals(&est, &s);
    assert!(rep.fraction_fallback > 0.0);
}

#[test]
fn fresnel_transmission_matches_the_fresnel_equations() {
    // Normal incidence: 1 - ((n - 1) / (n + 1))^2.
    assert!((fresnel_transmission(1.0, 1.5) - 0.96).abs() < 1e-12);
    // Brewster's angle (tan = n): the p-polarized reflection vanishes, so F = rs^2 / 2.
    let tb = 1.5f64.atan();
    let (ci, st) = (tb.cos(), tb.sin() / 1.5);
    let ct = (1.0 - st * st).sqrt();
    let rs = (ci - 1.5 * ct) / (ci + 1.5 * ct);
    assert!((fresnel_transmission(ci, 1.5) - (1.0 - 0.5 * rs * rs)).abs() < 1e-12);
    // Grazing: nothing enters; no coat: everything does; monotone in between.
    assert!(fresnel_transmission(0.0, 1.5) < 1e-12);
    assert_eq!(fresnel_transmission(0.3, 0.0), 1.0);
    let mut prev = 0.0;
    for k in 0..=100 {
        let t = fresnel_transmission(k as f64 / 100.0, 1.5);
        assert!(t >= prev - 1e-15, "not monotone at {k}");
        prev = t;
    }
}

#[test]
fn a_dielectric_coat_tilts_the_lambertian_estimate_and_the_coat_model_removes_it() {
    // Exact mesh normals, a coat of index 1.5 over the diffuse: the Fresnel fall-off toward
    // grazing angles is not Lambertian, so the bare model tilts the normals; fitting
    // rho T_i T_r (N . L) reproduces them.
    let s = scene(&SceneParams {
        bump: 0.0,
        coat_ior: 1.5,
        ..SceneParams::default()
    });
    let (_, _, bare) = run(&s, &NormalParams::default());
    let (_, _, coat) = run(
        &s,
        &NormalParams {
            fresnel_ior: 1.5,
            ..NormalParams::default()
        },
    );
    println!(
        "coat 1.5: bare model median {:.2} p90 {:.2} deg; coat model median {:.3} p90 {:.3} deg",
        bare.angle_median_deg, bare.angle_p90_deg, coat.angle_median_deg, coat.angle_p90_deg
    );
    assert!(
        bare.angle_median_deg > 1.0,
        "the bare model is biased: {:.3}",
        bare.angle_median_deg
    );
    assert!(
        coat.angle_median_deg < 0.1 && coat.angle_p90_deg < 0.5,
        "coat model: median {:.3} p90 {:.3}",
        coat.angle_median_deg,
        coat.angle_p90_deg
    );
}

/// Per evaluated texel, the slopes of `n` over the mesh normal along the two tangent
/// directions of the turntable: `across` (perpendicular to the y axis, the direction the
/// lights sweep) and `along` (toward the axis).
fn turntable_slopes(s: &Scene, t: usize, n: &Vector3<f64>) -> (f64, f64) {
    let m = s.mesh_normals[t].normalize();
    let across = m.cross(&Vector3::y()).normalize();
    let along = m.cross(&across);
    let q = n / n.dot(&m) - m;
    (q.dot(&across), q.dot(&along))
}

/// Median absolute difference of the estimated and the true slopes, across and along.
fn slope_errors(s: &Scene, est: &NormalEstimate) -> (f64, f64) {
    let ev = s.evaluated();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for &t in &ev {
        let (ea, eb) = turntable_slopes(s, t, &est.normals[t]);
        let (ta, tb) = turntable_slopes(s, t, &s.true_normals[t]);
        a.push((ea - ta).abs());
        b.push((eb - tb).abs());
    }
    (pct(a, 0.5), pct(b, 0.5))
}

#[test]
fn the_constrained_estimate_is_not_tilted_along_the_axis_by_a_coat() {
    // Exact mesh normals, a 1.5 coat over the diffuse, the bare Lambertian model: the full
    // estimate tilts the normals toward the turntable axis (the lights do not vary along it,
    // so only the observations' mean level fixes that tilt, and the coat's fall-off moves it);
    // the constrained one keeps the mesh's tilt there.
    let s = scene(&SceneParams {
        bump: 0.0,
        coat_ior: 1.5,
        ..SceneParams::default()
    });
    let full = estimate_normals(&s.input(), &NormalParams::default())
        .unwrap()
        .0;
    let con = estimate_normals(&s.input(), &NormalParams::constrained())
        .unwrap()
        .0;
    let (full_across, full_along) = slope_errors(&s, &full);
    let (con_across, con_along) = slope_errors(&s, &con);
    println!(
        "coat 1.5, exact mesh: slope error across / along the axis: full {full_across:.4} / \
         {full_along:.4}, constrained {con_across:.4} / {con_along:.4}"
    );
    assert!(
        full_along > 0.02,
        "the full estimate is tilted: {full_along}"
    );
    assert!(
        con_along < 0.1 * full_along && con_along < 0.002,
        "constrained along the axis: {con_along} (full {full_along})"
    );
    assert!(
        con_across < full_across.max(0.01),
        "{con_across} vs {full_across}"
    );
}

#[test]
fn the_constrained_estimate_recovers_the_slope_across_the_axis() {
    // Bumps in both directions, exact Lambertian data with a little noise: across the axis the
    // constrained estimate recovers the true slope; along it, the mesh's (zero) slope stays.
    let s = scene(&SceneParams {
        noise: 0.002,
        ..SceneParams::default()
    });
    let (est, rep) = estimate_normals(&s.input(), &NormalParams::constrained()).unwrap();
    let (across, along) = slope_errors(&s, &est);
    let mesh = NormalEstimate {
        normals: s.mesh_normals.clone(),
        ..est.clone()
    };
    let (mesh_across, mesh_along) = slope_errors(&s, &mesh);
    println!(
        "bumps: slope error across / along: constrained {across:.4} / {along:.4}, mesh \
         {mesh_across:.4} / {mesh_along:.4}; refined {:.3}",
        rep.fraction_refined
    );
    assert!(rep.fraction_refined > 0.5, "{rep:?}");
    // Measured 0.29 of the mesh's error (the prior toward the mesh normal shrinks the slopes).
    assert!(
        across < 0.4 * mesh_across,
        "across: {across} vs the mesh's {mesh_across}"
    );
    // Along the axis nothing is estimated: the error is the mesh's within the smoothing's reach.
    assert!(
        (along - mesh_along).abs() < 0.2 * mesh_along,
        "along: {along} vs the mesh's {mesh_along}"
    );
}

#[test]
fn the_holdout_check_tells_recovered_shape_from_fitted_model_error() {
    // A mesh without the bumps: the estimate predicts the held-out views far better.
    let bumpy = scene(&SceneParams {
        noise: 0.002,
        ..SceneParams::default()
    });
    let h = holdout_errors(&bumpy.input(), &NormalParams::constrained()).unwrap();
    // The exact mesh under data the model does not explain (a coat): no better than the mesh.
    let coated = scene(&SceneParams {
        bump: 0.0,
        coat_ior: 1.5,
        noise: 0.002,
        ..SceneParams::default()
    });
    let c = holdout_errors(&coated.input(), &NormalParams::constrained()).unwrap();
    println!(
        "holdout ratio: bumps {:.4} over {} texels, exact mesh under a coat {:.4} over {}",
        h.ratio(),
        h.texels,
        c.ratio(),
        c.texels
    );
    assert!(h.texels > bumpy.n() / 4 && c.texels > coated.n() / 4);
    assert!(h.ratio() < 0.5, "{h:?}");
    assert!(c.ratio() > 0.95, "{c:?}");
    // Deterministic, whatever the thread count.
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| holdout_errors(&bumpy.input(), &NormalParams::constrained()).unwrap());
    assert_eq!(one, h);
}
