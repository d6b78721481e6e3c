//! Physics checks of the per-point models.

use nalgebra::Vector3;
use proptest::prelude::*;
use wavetex_reflectance::{lambert, specular_lobe, torrance_sparrow, ShadingGeometry, MIN_COS_R};

fn v3() -> impl Strategy<Value = Vector3<f64>> {
    (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 + 1e-9 * a.abs().max(b.abs())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn models_are_non_negative(n in v3(), l in v3(), v in v3(),
                               kd in prop::array::uniform3(0.0f64..2.0),
                               ks in prop::array::uniform3(0.0f64..2.0),
                               sigma in 0.001f64..2.0,
                               e in prop::array::uniform3(0.0f64..50.0)) {
        let s = torrance_sparrow(ks, sigma, e, &n, &l, &v);
        prop_assert!(s.iter().all(|x| *x >= 0.0 && x.is_finite()));
        if let Some(g) = ShadingGeometry::new(&n, &l, &v) {
            let d = lambert(kd, e, g.cos_i);
            prop_assert!(d.iter().all(|x| *x >= 0.0 && x.is_finite()));
            if g.cos_i <= 0.0 {
                prop_assert!(d == [0.0; 3] && s == [0.0; 3]);
            }
            if g.cos_r <= 0.0 {
                prop_assert!(s == [0.0; 3]);
            }
        }
    }

    /// The BRDFs implied by the models, `I / (E cos theta_i)`, are reciprocal: swapping light and
    /// view leaves them unchanged (away from the `cos theta_r` clamp).
    #[test]
    fn brdfs_are_reciprocal(n in v3(), l in v3(), v in v3(),
                            ks in prop::array::uniform3(0.01f64..2.0),
                            sigma in 0.01f64..1.0) {
        // Light and view on the normal's side (reciprocity concerns lit, visible points).
        let l = if n.dot(&l) < 0.0 { -l } else { l };
        let v = if n.dot(&v) < 0.0 { -v } else { v };
        let g = ShadingGeometry::new(&n, &l, &v);
        prop_assume!(g.is_some());
        let g = g.unwrap();
        prop_assume!(g.cos_i > MIN_COS_R && g.cos_r > MIN_COS_R);
        let e = [1.0; 3];
        let fwd = torrance_sparrow(ks, sigma, e, &n, &l, &v);
        let bwd = torrance_sparrow(ks, sigma, e, &n, &v, &l);
        for c in 0..3 {
            prop_assert!(close(fwd[c] / g.cos_i, bwd[c] / g.cos_r), "{} {}", fwd[c] / g.cos_i, bwd[c] / g.cos_r);
        }
        let kd = [0.3, 0.5, 0.7];
        let d1 = lambert(kd, e, g.cos_i);
        let d2 = lambert(kd, e, g.cos_r);
        for c in 0..3 {
            prop_assert!(close(d1[c] / g.cos_i, d2[c] / g.cos_r));
        }
    }

    /// The lobe decreases with `alpha` and peaks at the mirror direction.
    #[test]
    fn lobe_is_monotone_in_alpha(sigma in 0.01f64..1.0, a in 0.0f64..1.5, b in 0.0f64..1.5,
                                 cos_r in 0.06f64..1.0) {
        let (lo, hi) = if a < b { (a, b) } else { (b, a) };
        prop_assert!(specular_lobe(sigma, lo, cos_r) >= specular_lobe(sigma, hi, cos_r));
        prop_assert!(close(specular_lobe(sigma, 0.0, cos_r), 1.0 / cos_r));
    }
}

#[test]
fn mirror_configuration_has_zero_alpha_and_known_peak() {
    let n = Vector3::new(0.0, 0.0, 1.0);
    let l = Vector3::new(0.6, 0.0, 0.8);
    let v = Vector3::new(-0.6, 0.0, 0.8);
    let g = ShadingGeometry::new(&n, &l, &v).unwrap();
    assert!(g.alpha.abs() < 1e-15);
    let s = torrance_sparrow([0.2, 0.3, 0.4], 0.1, [10.0, 10.0, 10.0], &n, &l, &v);
    for (c, k) in [0.2, 0.3, 0.4].iter().enumerate() {
        assert!(close(s[c], k * 10.0 / 0.8));
    }
    // Half a radian off the mirror direction: alpha is the angle between n and h.
    let v2 = Vector3::new(0.0, 0.6, 0.8);
    let g2 = ShadingGeometry::new(&n, &l, &v2).unwrap();
    let h = (l.normalize() + v2.normalize()).normalize();
    assert!(close(g2.alpha, h.z.acos()));
    assert!(ShadingGeometry::new(&Vector3::zeros(), &l, &v).is_none());
}

mod ggx {
    //! The GGX lobe: non-negative, reciprocal (the BRDF `lobe / cos(theta_i)` is symmetric in
    //! the light and the view), energy-conserving (a white furnace: with `K_s = F0` of the
    //! dielectric, so that the Fresnel term never exceeds 1, the directional albedo is at most
    //! 1 and, for smooth lobes, at least `F0`), and its derivative is that of its value.

    use super::*;
    use wavetex_reflectance::{ggx_lobe_dt, specular_geom, SpecularModel, GGX_F0};

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        #[test]
        fn ggx_is_non_negative_and_reciprocal(n in v3(), l in v3(), v in v3(), a in 0.02f64..1.0) {
            let (Some(g), Some(gs)) = (ShadingGeometry::new(&n, &l, &v), ShadingGeometry::new(&n, &v, &l)) else {
                return Ok(());
            };
            let (x, _) = ggx_lobe_dt(a, &g);
            prop_assert!(x >= 0.0 && x.is_finite());
            if g.cos_i <= 0.0 || g.cos_r <= 0.0 {
                prop_assert_eq!(x, 0.0);
            }
            if g.cos_i > MIN_COS_R && g.cos_r > MIN_COS_R {
                let (y, _) = ggx_lobe_dt(a, &gs);
                prop_assert!(close(x / g.cos_i, y / gs.cos_i), "{} vs {}", x / g.cos_i, y / gs.cos_i);
            }
        }

        #[test]
        fn ggx_derivative_matches_finite_difference(n in v3(), l in v3(), v in v3(), a in 0.03f64..0.9) {
            let Some(g) = ShadingGeometry::new(&n, &l, &v) else { return Ok(()) };
            let h = 1e-6f64;
            let (x, dx) = ggx_lobe_dt(a, &g);
            let fd = (ggx_lobe_dt(a * h.exp(), &g).0 - ggx_lobe_dt(a * (-h).exp(), &g).0) / (2.0 * h);
            prop_assert!((fd - dx).abs() <= 1e-6 * (1.0 + x.abs() + dx.abs()), "fd {} analytic {}", fd, dx);
        }
    }

    #[test]
    fn white_furnace_albedo_is_at_most_one() {
        // Directional albedo of the BRDF with K_s = F0 (Schlick's F, at most 1): the integral
        // over the hemisphere of f cos(theta_i), with f = lobe / cos(theta_i).
        let n = Vector3::new(0.0, 0.0, 1.0);
        for &a in &[0.05, 0.2, 0.5, 1.0] {
            for &view_deg in &[0.0f64, 45.0, 75.0] {
                let t = view_deg.to_radians();
                let v = Vector3::new(t.sin(), 0.0, t.cos());
                let (nt, np) = (400usize, 800usize);
                let mut albedo = 0.0;
                for i in 0..nt {
                    let th = (i as f64 + 0.5) / nt as f64 * std::f64::consts::FRAC_PI_2;
                    for j in 0..np {
                        let ph = (j as f64 + 0.5) / np as f64 * 2.0 * std::f64::consts::PI;
                        let l = Vector3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
                        let g = ShadingGeometry::new(&n, &l, &v).expect("geometry");
                        let s = specular_geom(SpecularModel::Ggx, [GGX_F0; 3], a, [1.0; 3], &g)[0];
                        // lobe = f cos_i (radiance per unit irradiance E), dOmega = sin th dth dph.
                        albedo += s
                            * th.sin()
                            * (std::f64::consts::FRAC_PI_2 / nt as f64)
                            * (2.0 * std::f64::consts::PI / np as f64);
                    }
                }
                assert!(
                    albedo <= 1.0 + 1e-3,
                    "a {a} view {view_deg}: albedo {albedo}"
                );
                // Smooth lobes reflect nearly F0 at moderate angles: F >= F0, and what is lost is
                // the GGX mass of half vectors beyond 45 degrees (light below the horizon; 1 -
                // 1 / (1 + a^2) = 3.8% at a = 0.2) plus a little Smith shadowing.
                if a <= 0.2 && view_deg <= 45.0 {
                    assert!(
                        albedo > 0.9 * GGX_F0,
                        "a {a} view {view_deg}: albedo {albedo}"
                    );
                }
            }
        }
    }
}
