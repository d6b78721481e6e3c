//! No NaN or infinity escapes into any parameter, for any input; invalid sizes are errors.

mod common;

use nalgebra::{Point3, Unit, Vector3};
use proptest::prelude::*;
use wavetex_geometry::Light;
use wavetex_reflectance::{
    fit, shade_texels, FitError, FitInput, FitParams, TexelGraph, TexelStatus, ViewCondition,
};

fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -3.0f64..3.0,
        1 => Just(0.0),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(-f64::INFINITY),
        1 => Just(1e300),
        1 => Just(1e-300),
    ]
}

fn wild32() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => -2.0f32..2.0,
        1 => Just(0.0f32),
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::MAX),
        1 => Just(1.0f32), // saturated-looking constant
    ]
}

fn vec3() -> impl Strategy<Value = Vector3<f64>> {
    (wild(), wild(), wild()).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

fn light() -> impl Strategy<Value = Light> {
    prop_oneof![
        (vec3(), prop::array::uniform3(wild())).prop_map(|(p, i)| Light::Point {
            position: Point3::from(p),
            intensity: i
        }),
        (vec3(), prop::array::uniform3(wild())).prop_map(|(d, i)| Light::Directional {
            direction: Unit::new_unchecked(d),
            intensity: i
        }),
    ]
}

#[derive(Debug)]
struct Case {
    positions: Vec<Point3<f64>>,
    normals: Vec<Vector3<f64>>,
    views: Vec<ViewCondition>,
    diffuse: Vec<[f32; 3]>,
    specular: Vec<[f32; 3]>,
    weight: Vec<f32>,
    lit: Vec<bool>,
    offsets: Vec<u32>,
    neighbors: Vec<u32>,
}

fn case() -> impl Strategy<Value = Case> {
    (0usize..7, 0usize..5).prop_flat_map(|(n, nv)| {
        let m = n * nv;
        (
            prop::collection::vec(vec3().prop_map(Point3::from), n),
            prop::collection::vec(vec3(), n),
            prop::collection::vec(
                (vec3(), light()).prop_map(|(c, light)| ViewCondition {
                    camera_center: Point3::from(c),
                    light,
                }),
                nv,
            ),
            prop::collection::vec(prop::array::uniform3(wild32()), m),
            prop::collection::vec(prop::array::uniform3(wild32()), m),
            prop::collection::vec(wild32(), m),
            prop::collection::vec(any::<bool>(), m),
            prop::collection::vec(prop::collection::vec(0..n.max(1) as u32, 0..4), n),
        )
            .prop_map(
                move |(positions, normals, views, diffuse, specular, weight, lit, adj)| {
                    let mut offsets = vec![0u32];
                    let mut neighbors = Vec::new();
                    for a in adj {
                        if n > 0 {
                            neighbors.extend(a);
                        }
                        offsets.push(neighbors.len() as u32);
                    }
                    Case {
                        positions,
                        normals,
                        views,
                        diffuse,
                        specular,
                        weight,
                        lit,
                        offsets,
                        neighbors,
                    }
                },
            )
    })
}

impl Case {
    fn input(&self) -> FitInput<'_> {
        FitInput {
            positions: &self.positions,
            normals: &self.normals,
            views: &self.views,
            diffuse: &self.diffuse,
            specular: &self.specular,
            weight: &self.weight,
            lit: &self.lit,
            graph: TexelGraph {
                offsets: &self.offsets,
                neighbors: &self.neighbors,
            },
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn parameters_are_always_finite(c in case(), fixed_noise in prop::option::of(wild())) {
        let mut params = FitParams::default();
        if let Some(s) = fixed_noise {
            params.noise = wavetex_reflectance::NoiseLevel::Fixed(s);
        }
        let (p, report) = fit(&c.input(), &params).unwrap();
        let n = c.positions.len();
        prop_assert_eq!(p.kd.len(), n);
        prop_assert_eq!(p.status.len(), n);
        for t in 0..n {
            prop_assert!(p.kd[t].iter().chain(&p.ks[t]).all(|x| x.is_finite() && *x >= 0.0), "{:?}", p);
            prop_assert!(p.sigma[t].is_finite());
            prop_assert!(p.sigma[t] as f64 >= params.sigma_min * 0.999 && p.sigma[t] as f64 <= params.sigma_max * 1.001);
        }
        prop_assert!(report.noise_level.is_finite() && report.significance_threshold.is_finite());
        prop_assert!(serde_json::to_string(&report).is_ok());
        // Rendering the result stays finite too.
        for (v, view) in c.views.iter().enumerate() {
            let mut d = vec![[0f32; 3]; n];
            let mut s = vec![[0f32; 3]; n];
            shade_texels(&c.positions, &c.normals, &p, view, &c.lit[v * n..(v + 1) * n], &mut d, &mut s).unwrap();
            prop_assert!(d.iter().chain(&s).all(|x| x.iter().all(|y| y.is_finite())));
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// A plausible capture with a few entries corrupted (NaN, infinities, huge values, zero or
    /// degenerate normals, lights on the surface) still yields finite parameters, and the LM path
    /// is exercised.
    #[test]
    fn corrupted_capture_stays_finite(
        corrupt in prop::collection::vec((0usize..10_000, wild32(), 0u8..6), 1..40),
        noise in 0.0f64..0.05,
        seed in 0u64..1000,
    ) {
        let mut syn = common::sphere(6, 12, 12, 1, noise, seed);
        let n = syn.positions.len();
        let m = syn.diffuse.len();
        for (i, val, what) in corrupt {
            let (k, t) = (i % m, i % n);
            match what {
                0 => syn.diffuse[k][i % 3] = val,
                1 => syn.specular[k][i % 3] = val,
                2 => syn.weight[k] = val,
                3 => syn.normals[t] = Vector3::new(val as f64, 0.0, 0.0),
                4 => syn.positions[t] = Point3::new(val as f64, 1.0, 0.0),
                _ => {
                    let v = i % syn.views.len();
                    syn.views[v].light = Light::Point {
                        position: syn.positions[t],
                        intensity: [val as f64; 3],
                    };
                }
            }
        }
        let params = FitParams::default();
        let (p, report) = fit(&syn.input(), &params).unwrap();
        for t in 0..n {
            prop_assert!(p.kd[t].iter().chain(&p.ks[t]).all(|x| x.is_finite() && *x >= 0.0));
            prop_assert!(p.sigma[t].is_finite() && p.sigma[t] > 0.0);
        }
        prop_assert!(report.diffuse_residual.median.is_finite());
        prop_assert!(report.specular_residual.p95.is_finite());
    }
}

#[test]
fn all_saturated_texels_are_unobserved() {
    let positions = vec![Point3::new(0.0, 0.0, 1.0), Point3::new(0.1, 0.0, 1.0)];
    let normals = vec![Vector3::z(), Vector3::z()];
    let views = vec![ViewCondition {
        camera_center: Point3::new(0.0, 0.0, 4.0),
        light: Light::Point {
            position: Point3::new(1.0, 0.0, 4.0),
            intensity: [20.0; 3],
        },
    }];
    let offsets = [0u32, 1, 2];
    let neighbors = [1u32, 0];
    let input = FitInput {
        positions: &positions,
        normals: &normals,
        views: &views,
        diffuse: &[[1.0; 3]; 2],
        specular: &[[1.0; 3]; 2],
        weight: &[0.0; 2],
        lit: &[true; 2],
        graph: TexelGraph {
            offsets: &offsets,
            neighbors: &neighbors,
        },
    };
    let (p, r) = fit(&input, &FitParams::default()).unwrap();
    assert_eq!(p.status, vec![TexelStatus::Unobserved; 2]);
    assert_eq!(r.unobserved, 2);
    assert_eq!(p.kd, vec![[0.0; 3]; 2]);
}

#[test]
fn inconsistent_sizes_are_errors() {
    let positions = vec![Point3::origin(); 2];
    let normals = vec![Vector3::z(); 2];
    let offsets = [0u32, 1, 2];
    let bad_neighbors = [1u32, 5];
    let good_neighbors = [1u32, 0];
    let base = FitInput {
        positions: &positions,
        normals: &normals,
        views: &[],
        diffuse: &[],
        specular: &[],
        weight: &[],
        lit: &[],
        graph: TexelGraph {
            offsets: &offsets,
            neighbors: &good_neighbors,
        },
    };
    assert!(fit(&base, &FitParams::default()).is_ok());
    let mut bad = base;
    bad.graph.neighbors = &bad_neighbors;
    match fit(&bad, &FitParams::default()) {
        Err(FitError::InvalidInput { field, .. }) => assert_eq!(field, "graph.neighbors[1]"),
        other => panic!("{other:?}"),
    }
    let mut bad = base;
    bad.normals = &normals[..1];
    assert!(matches!(
        fit(&bad, &FitParams::default()),
        Err(FitError::InvalidInput { .. })
    ));
    let mut bad = base;
    bad.graph.offsets = &offsets[..2];
    assert!(fit(&bad, &FitParams::default()).is_err());
}
