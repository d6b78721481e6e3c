//! The interactive path (`msaa`): the visibility buffer against `rasterize`, its resolve against
//! `texels_to_pixels`, and back-face culling (`Mesh::is_closed_outward`, `cull_back_faces`).

mod common;

use common::{cube, uv_sphere};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wavetex_geometry::{
    rasterize, rasterize_visibility, rendered_texels, texels_to_pixels, Atlas, AtlasParams, Camera,
    Light, Mesh, RasterParams, ShadowMap, ShadowParams,
};

/// A bumpy closed sphere (radius varying with direction), outward.
fn bumpy_sphere() -> Mesh {
    let m = uv_sphere(Point3::origin(), 1.0, 40, 20);
    let pos = m
        .positions
        .iter()
        .map(|p| {
            let v = p.coords;
            let r = 1.0 + 0.12 * (5.0 * v.x).sin() * (4.0 * v.y).cos() + 0.05 * (7.0 * v.z).sin();
            Point3::from(v * r)
        })
        .collect();
    Mesh::from_triangles(pos, m.triangles.clone()).expect("bumpy sphere")
}

/// Cameras around the object at random distances and heights (seeded).
fn cameras(n: usize, w: u32, h: u32, seed: u64) -> Vec<Camera> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let d: f64 = rng.random_range(2.6..5.0);
            let y: f64 = rng.random_range(-1.5..1.5);
            Camera::look_at(
                w,
                h,
                rng.random_range(0.8..1.6) * f64::from(w),
                Point3::new(d * a.cos(), y, d * a.sin()),
                Point3::new(
                    rng.random_range(-0.2..0.2),
                    rng.random_range(-0.2..0.2),
                    0.0,
                ),
                Vector3::y(),
            )
        })
        .collect()
}

fn params(n: u32, cull: bool) -> RasterParams {
    RasterParams {
        samples_per_axis: n,
        cull_back_faces: cull,
        ..RasterParams::default()
    }
}

#[test]
fn closed_outward_meshes_are_recognised() {
    assert!(cube(Point3::origin(), 1.0).is_closed_outward());
    assert!(uv_sphere(Point3::new(1.0, 2.0, 3.0), 0.5, 12, 6).is_closed_outward());
    assert!(bumpy_sphere().is_closed_outward());
    // Inward orientation: every triangle flipped.
    let c = cube(Point3::origin(), 1.0);
    let flipped: Vec<[u32; 3]> = c.triangles.iter().map(|t| [t[0], t[2], t[1]]).collect();
    let inward = Mesh::from_triangles(c.positions.clone(), flipped).expect("inward cube");
    assert!(!inward.is_closed_outward());
    // Open: one triangle missing.
    let open = Mesh::from_triangles(c.positions.clone(), c.triangles[1..].to_vec()).expect("open");
    assert!(!open.is_closed_outward());
    // One triangle flipped: inconsistent orientation.
    let mut bad = c.triangles.clone();
    bad[3] = [bad[3][0], bad[3][2], bad[3][1]];
    let bad = Mesh::from_triangles(c.positions.clone(), bad).expect("inconsistent");
    assert!(!bad.is_closed_outward());
    // A seam: the vertices of two faces duplicated at the same positions is still closed.
    let mut pos = c.positions.clone();
    let mut tris = c.triangles.clone();
    for t in tris.iter_mut().take(4) {
        for v in t.iter_mut() {
            pos.push(pos[*v as usize]);
            *v = (pos.len() - 1) as u32;
        }
    }
    let seam = Mesh::from_triangles(pos, tris).expect("seam");
    assert!(seam.is_closed_outward());
}

#[test]
fn visibility_buffer_sees_the_triangles_rasterize_sees() {
    let mesh = bumpy_sphere();
    for (k, cam) in cameras(6, 96, 80, 7).iter().enumerate() {
        for n in [1u32, 2, 3] {
            let exact = rasterize(&mesh, cam, &params(n, false));
            let vis = rasterize_visibility(&mesh, cam, &params(n, false));
            let got = vis.triangles();
            let want = exact.triangles();
            assert_eq!(got.len(), want.len());
            // The same sub-samples covered (the same edge functions and rule).
            for (g, w) in got.iter().zip(want) {
                assert_eq!(*g == u32::MAX, *w == u32::MAX, "camera {k}, n {n}");
            }
            // The same nearest triangle but where two surfaces tie within rounding.
            let differ = got.iter().zip(want).filter(|(g, w)| g != w).count();
            assert!(
                differ * 1000 <= want.len(),
                "camera {k}, n {n}: {differ} of {} sub-samples see another triangle",
                want.len()
            );
        }
    }
}

#[test]
fn culling_back_faces_of_a_closed_mesh_keeps_the_samples() {
    let mesh = bumpy_sphere();
    assert!(mesh.is_closed_outward());
    for cam in &cameras(5, 80, 80, 11) {
        let all = rasterize(&mesh, cam, &params(2, false));
        let culled = rasterize(&mesh, cam, &params(2, true));
        assert_eq!(all.triangles(), culled.triangles());
        assert_eq!(all.barycentrics(), culled.barycentrics());
        assert_eq!(all.depths(), culled.depths());
        let vis_all = rasterize_visibility(&mesh, cam, &params(2, false));
        let vis_culled = rasterize_visibility(&mesh, cam, &params(2, true));
        assert_eq!(vis_all.triangles(), vis_culled.triangles());
    }
    // An open mesh seen through its hole shows back faces, which culling removes: the option
    // is only for closed meshes.
    let open = Mesh::from_triangles(mesh.positions.clone(), mesh.triangles[40..].to_vec())
        .expect("open sphere");
    let top = Camera::look_at(
        64,
        64,
        80.0,
        Point3::new(0.0, 0.0, 4.0),
        Point3::origin(),
        Vector3::y(),
    );
    let hits =
        |r: &wavetex_geometry::Raster| r.triangles().iter().filter(|&&t| t != u32::MAX).count();
    let (all, culled) = (
        rasterize(&open, &top, &params(1, false)),
        rasterize(&open, &top, &params(1, true)),
    );
    assert!(
        hits(&culled) < hits(&all),
        "{} {}",
        hits(&culled),
        hits(&all)
    );
}

#[test]
fn culled_shadow_maps_light_the_same_texels() {
    let mesh = bumpy_sphere();
    let cams = cameras(4, 64, 64, 3);
    let atlas = Atlas::build(&mesh, &cams, &AtlasParams::default());
    let lights = [
        Light::Point {
            position: Point3::new(3.0, 2.0, 1.0),
            intensity: [1.0; 3],
        },
        Light::Directional {
            direction: nalgebra::Unit::new_normalize(Vector3::new(-1.0, 0.5, 0.3)),
            intensity: [1.0; 3],
        },
    ];
    for light in &lights {
        let map = |cull| {
            ShadowMap::build(
                &mesh,
                light,
                &ShadowParams {
                    resolution: 256,
                    cull_back_faces: cull,
                    ..ShadowParams::default()
                },
            )
        };
        let (all, culled) = (map(false), map(true));
        let pos = atlas.texel_positions();
        let nrm = atlas.texel_normals();
        let lit: Vec<bool> = pos.iter().zip(nrm).map(|(p, n)| all.lit(p, n)).collect();
        let lit_c: Vec<bool> = pos.iter().zip(nrm).map(|(p, n)| culled.lit(p, n)).collect();
        let differ = lit.iter().zip(&lit_c).filter(|(a, b)| a != b).count();
        assert!(
            differ * 1000 <= lit.len(),
            "{light:?}: {differ} of {} texels",
            lit.len()
        );
        assert!(lit.iter().any(|&l| l) && lit.iter().any(|&l| !l));
    }
}

/// Texel values varying smoothly over the surface: an affine function of the texel's point.
fn smooth_texels(atlas: &Atlas) -> Vec<[f32; 3]> {
    atlas
        .texel_positions()
        .iter()
        .map(|p| {
            let v = p.coords.cast::<f32>();
            [
                0.5 + 0.2 * v.x,
                0.4 + 0.3 * v.y - 0.1 * v.z,
                0.6 - 0.25 * v.z,
            ]
        })
        .collect()
}

#[test]
fn the_resolve_matches_texels_to_pixels_in_coverage_and_within_a_texel_in_colour() {
    let mesh = bumpy_sphere();
    let cams = cameras(6, 96, 96, 21);
    let atlas = Atlas::build(&mesh, &cams, &AtlasParams::default());
    let constant = vec![[0.25f32, 0.5, 1.0]; atlas.texel_count];
    let smooth = smooth_texels(&atlas);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let noise: Vec<[f32; 3]> = (0..atlas.texel_count)
        .map(|_| {
            [
                rng.random::<f32>(),
                rng.random::<f32>(),
                rng.random::<f32>(),
            ]
        })
        .collect();
    for (k, cam) in cams.iter().enumerate() {
        let raster = rasterize(&mesh, cam, &params(2, false));
        let vis = rasterize_visibility(&mesh, cam, &params(2, true));
        assert_eq!(
            vis.rendered_texels(&atlas),
            rendered_texels(&atlas, &raster)
        );
        for (name, texels, tol) in [
            ("constant", &constant, 1e-5f64),
            ("smooth", &smooth, 0.01),
            // Noise: a new value per texel, so a pixel's lookups at four points and at their
            // centroid may differ by the values' range; only the RMSE is bounded.
            ("noise", &noise, 1.0),
        ] {
            let (want, want_cov) = texels_to_pixels(&atlas, &raster, texels);
            let (got, got_cov) = vis.texels_to_pixels(&atlas, texels);
            assert_eq!(got_cov, want_cov, "camera {k}: coverage");
            let mut se = 0.0;
            let mut n = 0usize;
            for (g, w) in got.iter().zip(&want) {
                for c in 0..3 {
                    let d = f64::from(g[c]) - f64::from(w[c]);
                    assert!(d.abs() <= tol, "camera {k}, {name}: {g:?} against {w:?}");
                    se += d * d;
                    n += 1;
                }
            }
            let rmse = (se / n as f64).sqrt();
            println!("camera {k}, {name}: RMSE {rmse:.2e}");
            // Noise has a new value per texel: one lookup at the centroid against four around
            // it differs most, and still stays well under a tenth of the values' range.
            let bound = match name {
                "constant" => 1e-6,
                "smooth" => 1e-3,
                _ => 0.05,
            };
            assert!(rmse <= bound, "camera {k}, {name}: RMSE {rmse}");
        }
    }
}
