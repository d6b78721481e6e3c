//! The model renderer on a self-made sphere: model shading plus the residual for captured,
//! turntable-interpolated and relit conditions; the relighting transfer; rasterization.
#![allow(clippy::needless_range_loop)]

use std::borrow::Cow;

use nalgebra::{Point3, Unit, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wavetex_geometry::{Atlas, AtlasParams, Camera, Light, Mesh};
use wavetex_reflectance::{Parameters, TexelStatus};
use wavetex_render::{
    lit_mask, model_texels, render_texel_values, same_light_geometry, transfer_factors, Condition,
    ModelParts, ModelView, RenderOptions, ResidualViews,
};

fn uv_sphere(r: f64, segments: u32, rings: u32) -> Mesh {
    let mut p = vec![Point3::new(0.0, 0.0, r)];
    for i in 1..rings {
        let th = std::f64::consts::PI * i as f64 / rings as f64;
        for j in 0..segments {
            let ph = 2.0 * std::f64::consts::PI * j as f64 / segments as f64;
            p.push(Point3::from(
                r * Vector3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()),
            ));
        }
    }
    p.push(Point3::new(0.0, 0.0, -r));
    let south = (p.len() - 1) as u32;
    let ring = |i: u32, j: u32| 1 + (i - 1) * segments + (j % segments);
    let mut t = Vec::new();
    for j in 0..segments {
        t.push([0, ring(1, j), ring(1, j + 1)]);
    }
    for i in 1..rings - 1 {
        for j in 0..segments {
            let (a, b, c, d) = (
                ring(i, j),
                ring(i, j + 1),
                ring(i + 1, j),
                ring(i + 1, j + 1),
            );
            t.push([a, c, d]);
            t.push([a, d, b]);
        }
    }
    for j in 0..segments {
        t.push([south, ring(rings - 1, j + 1), ring(rings - 1, j)]);
    }
    Mesh::from_triangles(p, t).expect("sphere")
}

/// Residual component stored view-major, as the facade's decoder gives it.
struct Views {
    n_texels: usize,
    data: Vec<[f32; 3]>,
}

impl Views {
    fn view(&self, view: usize) -> &[[f32; 3]] {
        &self.data[view * self.n_texels..(view + 1) * self.n_texels]
    }
}

/// The components, as the renderer reads them.
struct Components(Vec<Views>);

impl std::ops::Index<usize> for Components {
    type Output = Views;
    fn index(&self, k: usize) -> &Views {
        &self.0[k]
    }
}

impl ResidualViews for Components {
    fn components(&self) -> usize {
        self.0.len()
    }

    fn view(
        &self,
        _model: &ModelParts<'_>,
        comp: usize,
        view: usize,
        _texels: Option<&[bool]>,
    ) -> Cow<'_, [[f32; 3]]> {
        Cow::Borrowed(self.0[comp].view(view))
    }
}

struct Fixture {
    mesh: Mesh,
    atlas: Atlas,
    params: Parameters,
    conditions: Vec<Condition>,
    cameras: Vec<Camera>,
    residual: Components,
}

impl Fixture {
    fn view(&self) -> ModelView<'_, Components> {
        ModelView {
            mesh: &self.mesh,
            atlas: &self.atlas,
            params: &self.params,
            conditions: &self.conditions,
            residual: &self.residual,
            captured: None,
        }
    }
}

/// Turntable angle `deg`: camera and point light turned together about the y axis.
fn turntable(deg: f64) -> (Camera, Light) {
    let a = deg.to_radians();
    let eye = Point3::new(3.0 * a.cos(), 0.8, 3.0 * a.sin());
    let cam = Camera::look_at(48, 48, 50.0, eye, Point3::origin(), Vector3::y());
    let b = a + 0.4;
    let light = Light::Point {
        position: Point3::new(4.0 * b.cos(), 2.0, 4.0 * b.sin()),
        intensity: [20.0, 18.0, 16.0],
    };
    (cam, light)
}

/// A sphere with seeded random parameters, `views` turntable conditions and `components`
/// random residual components.
fn fixture(views: usize, components: usize, ks: f32) -> Fixture {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mesh = uv_sphere(1.0, 16, 8);
    let (cameras, lights): (Vec<Camera>, Vec<Light>) = (0..views)
        .map(|v| turntable(360.0 * v as f64 / views as f64))
        .unzip();
    let atlas = Atlas::build(
        &mesh,
        &cameras,
        &AtlasParams {
            texels_per_pixel: 1.0,
            ..Default::default()
        },
    );
    let nt = atlas.texel_count;
    let params = Parameters {
        kd: (0..nt)
            .map(|_| [rng.random_range(0.2..0.8), rng.random_range(0.2..0.8), 0.5])
            .collect(),
        ks: vec![[ks; 3]; nt],
        sigma: vec![0.2; nt],
        status: vec![TexelStatus::Fitted; nt],
        normals: Vec::new(),
        lobe: Default::default(),
    };
    let conditions = cameras
        .iter()
        .zip(&lights)
        .enumerate()
        .map(|(v, (c, l))| Condition {
            camera_center: c.center(),
            light: *l,
            turntable_deg: Some(360.0 * v as f64 / views as f64),
        })
        .collect();
    let residual = (0..components)
        .map(|_| Views {
            n_texels: nt,
            data: (0..views * nt)
                .map(|_| {
                    [
                        rng.random_range(-0.1..0.1),
                        rng.random_range(-0.1..0.1),
                        0.05,
                    ]
                })
                .collect(),
        })
        .collect();
    Fixture {
        mesh,
        atlas,
        params,
        conditions,
        cameras,
        residual: Components(residual),
    }
}

fn model_only(f: &Fixture, cond: &Condition, res: u32) -> Vec<[f32; 3]> {
    let lit = lit_mask(&f.mesh, &f.atlas, &cond.light, res);
    let (d, s) = model_texels(&f.atlas, &f.params, cond, &lit);
    d.iter()
        .zip(&s)
        .map(|(a, b)| [a[0] + b[0], a[1] + b[1], a[2] + b[2]])
        .collect()
}

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() <= 1e-6 * (1.0 + b.abs())
}

#[test]
fn without_residual_the_values_are_the_shadowed_model() {
    let f = fixture(6, 2, 0.3);
    let opts = RenderOptions {
        residual: false,
        shadow_resolution: 256,
        ..RenderOptions::default()
    };
    let cond = f.conditions[1];
    let got = f.view().texel_values(&cond, &opts);
    assert_eq!(got, model_only(&f, &cond, 256));
    // Cast shadows matter: some used texels are unlit and get no light at all.
    let lit = lit_mask(&f.mesh, &f.atlas, &cond.light, 256);
    let dark = (0..f.atlas.texel_count)
        .filter(|&t| f.atlas.is_texel_used(t) && !lit[t])
        .count();
    assert!(dark > 0, "the sphere's far side is in shadow");
    assert!((0..f.atlas.texel_count)
        .filter(|&t| !lit[t])
        .all(|t| got[t] == [0.0; 3]));
}

#[test]
fn a_captured_condition_adds_its_residual_components_as_is() {
    let f = fixture(6, 2, 0.3);
    let opts = RenderOptions {
        shadow_resolution: 256,
        ..RenderOptions::default()
    };
    for v in [0, 3] {
        let got = f.view().texel_values(&f.conditions[v], &opts);
        let base = model_only(&f, &f.conditions[v], 256);
        for t in 0..f.atlas.texel_count {
            for c in 0..3 {
                let want = base[t][c] + f.residual[0].view(v)[t][c] + f.residual[1].view(v)[t][c];
                assert!(
                    close(got[t][c], want),
                    "view {v} texel {t}: {} vs {want}",
                    got[t][c]
                );
            }
        }
    }
}

#[test]
fn a_turntable_angle_between_captures_blends_the_two_neighbours_linearly() {
    let f = fixture(6, 1, 0.3);
    let opts = RenderOptions {
        shadow_resolution: 256,
        ..RenderOptions::default()
    };
    // 15 degrees: a quarter of the way from view 0 (0 degrees) to view 1 (60 degrees).
    let (cam, light) = turntable(15.0);
    let cond = Condition {
        camera_center: cam.center(),
        light,
        turntable_deg: Some(15.0),
    };
    assert!(same_light_geometry(
        &f.conditions[0],
        &cond,
        &Point3::origin()
    ));
    let got = f.view().texel_values(&cond, &opts);
    let base = model_only(&f, &cond, 256);
    for t in 0..f.atlas.texel_count {
        for c in 0..3 {
            let want = base[t][c]
                + 0.75 * f.residual[0].view(0)[t][c]
                + 0.25 * f.residual[0].view(1)[t][c];
            assert!(
                (got[t][c] - want).abs() < 1e-5,
                "texel {t}: {} vs {want}",
                got[t][c]
            );
        }
    }
}

#[test]
fn a_moved_light_transfers_the_residual_by_the_diffuse_ratio() {
    // No specular lobe: the transfer is the ratio of new to captured diffuse shading.
    let f = fixture(1, 1, 0.0);
    let opts = RenderOptions {
        shadow_resolution: 256,
        ..RenderOptions::default()
    };
    let captured = f.conditions[0];
    let moved = Condition {
        light: Light::Point {
            position: Point3::new(1.0, 4.0, -1.0),
            intensity: [20.0, 18.0, 16.0],
        },
        ..captured
    };
    assert!(!same_light_geometry(&captured, &moved, &Point3::origin()));
    let got = f.view().texel_values(&moved, &opts);
    let base = model_only(&f, &moved, 256);
    let old = model_only(&f, &captured, 256);
    let luma = |c: &[f32; 3]| (c[0] + c[1] + c[2]) / 3.0;
    let (mut scaled, mut dropped) = (0, 0);
    for t in 0..f.atlas.texel_count {
        let (a, b) = (luma(&base[t]), luma(&old[t]));
        // With K_s = 0 the diffuse share is b / (b + 1e-6).
        let ratio = if b > 1e-6 {
            (a / b).min(4.0) * b / (b + 1e-6)
        } else {
            0.0
        };
        if b > 1e-6 && a > 1e-6 {
            scaled += 1;
        } else {
            dropped += 1;
        }
        for c in 0..3 {
            let want = base[t][c] + ratio * f.residual[0].view(0)[t][c];
            assert!(
                (got[t][c] - want).abs() < 1e-4,
                "texel {t}: {} vs {want}",
                got[t][c]
            );
        }
    }
    assert!(
        scaled > 0 && dropped > 0,
        "{scaled} scaled, {dropped} dropped"
    );
}

#[test]
fn the_transfer_is_clamped_and_fades_under_a_highlight() {
    let d = [[0.2f32; 3], [1.0; 3], [0.3; 3], [0.2; 3]];
    let dk = [[0.1f32; 3], [0.1; 3], [0.0; 3], [0.1; 3]];
    let sk = [[0.0f32; 3], [0.0; 3], [0.0; 3], [0.1; 3]];
    let f = transfer_factors(&d, &dk, &sk);
    assert!((f[0] - 2.0).abs() < 1e-4, "{}", f[0]);
    assert!((f[1] - 4.0).abs() < 1e-4, "clamped: {}", f[1]);
    assert_eq!(f[2], 0.0, "unlit in the captured view");
    assert!((f[3] - 2.0 / 5.0).abs() < 1e-4, "highlight share: {}", f[3]);
}

#[test]
fn light_geometry_follows_the_turntable_and_the_light_kind() {
    let c = |deg: f64| {
        let (cam, light) = turntable(deg);
        Condition {
            camera_center: cam.center(),
            light,
            turntable_deg: Some(deg),
        }
    };
    let o = Point3::origin();
    assert!(same_light_geometry(&c(0.0), &c(100.0), &o));
    let mut far = c(0.0);
    far.light = Light::Point {
        position: Point3::new(0.0, -4.0, 0.0),
        intensity: [1.0; 3],
    };
    assert!(!same_light_geometry(&c(0.0), &far, &o));
    let (l, _) = c(0.0).light.incident(&o);
    let mut dir = c(0.0);
    dir.light = Light::Directional {
        direction: Unit::new_normalize(l),
        intensity: [1.0; 3],
    };
    assert!(
        !same_light_geometry(&c(0.0), &dir, &o),
        "point vs directional"
    );
}

#[test]
fn rendering_is_the_rasterized_texel_values() {
    let f = fixture(6, 1, 0.3);
    let opts = RenderOptions {
        samples_per_axis: 2,
        shadow_resolution: 256,
        ..RenderOptions::default()
    };
    let (cam, light) = (f.cameras[2], f.conditions[2].light);
    let r = f.view().render(&cam, &light, Some(120.0), &opts);
    assert_eq!((r.width, r.height), (48, 48));
    let texels = f.view().texel_values(&f.conditions[2], &opts);
    let want = render_texel_values(&f.mesh, &f.atlas, &cam, &texels, 2);
    assert_eq!(r, want);
    // The sphere covers the middle of the view and not the corners; edge pixels are partial.
    assert_eq!(r.alpha[24 * 48 + 24], 1.0);
    assert_eq!(r.alpha[0], 0.0);
    assert!(r.alpha.iter().any(|&a| a > 0.0 && a < 1.0));
    assert_eq!(r.rgb[0], [0.0; 3]);
    // Zero sub-samples count as one.
    assert_eq!(
        render_texel_values(&f.mesh, &f.atlas, &cam, &texels, 0),
        render_texel_values(&f.mesh, &f.atlas, &cam, &texels, 1)
    );
}

/// A residual that honours the texel flags strictly: zero wherever a texel was not asked for,
/// and it counts the texels asked for.
struct Strict<'a> {
    inner: &'a Components,
    asked: std::sync::Mutex<Vec<usize>>,
}

impl ResidualViews for Strict<'_> {
    fn components(&self) -> usize {
        self.inner.components()
    }

    fn view(
        &self,
        _model: &ModelParts<'_>,
        comp: usize,
        view: usize,
        texels: Option<&[bool]>,
    ) -> Cow<'_, [[f32; 3]]> {
        let full = self.inner[comp].view(view);
        let flags = texels.expect("render asks for the texels it sees");
        self.asked
            .lock()
            .unwrap()
            .push(flags.iter().filter(|&&f| f).count());
        Cow::Owned(
            full.iter()
                .zip(flags)
                .map(|(v, &f)| if f { *v } else { [0.0; 3] })
                .collect(),
        )
    }
}

/// `render` asks the residual for the patches its camera sees alone (about half the sphere), and
/// the image is the one the whole residual gives: every texel the rasterization reads was asked
/// for.
#[test]
fn rendering_asks_only_for_the_texels_it_sees() {
    let f = fixture(6, 2, 0.3);
    let opts = RenderOptions {
        samples_per_axis: 2,
        shadow_resolution: 256,
        ..RenderOptions::default()
    };
    let strict = Strict {
        inner: &f.residual,
        asked: std::sync::Mutex::new(Vec::new()),
    };
    let seen = ModelView {
        mesh: &f.mesh,
        atlas: &f.atlas,
        params: &f.params,
        conditions: &f.conditions,
        residual: &strict,
        captured: None,
    };
    for (cam, deg) in [(f.cameras[1], 60.0), (f.cameras[4], 250.0)] {
        let light = f.conditions[1].light;
        let want = f.view().render(&cam, &light, Some(deg), &opts);
        let got = seen.render(&cam, &light, Some(deg), &opts);
        assert_eq!(got, want);
    }
    let asked = strict.asked.lock().unwrap().clone();
    let nt = f.atlas.texel_count;
    assert!(!asked.is_empty());
    for n in asked {
        assert!(n > nt / 5 && n < nt * 4 / 5, "{n} of {nt} texels asked for");
    }
}

/// A view too large for one raster strip ([`wavetex_render::RASTER_STRIP_BYTES`]) renders in
/// strips to the same image as one whole raster.
#[test]
fn a_large_view_renders_in_strips_to_the_same_image() {
    let f = fixture(6, 1, 0.3);
    let opts = RenderOptions {
        samples_per_axis: 4,
        shadow_resolution: 256,
        ..RenderOptions::default()
    };
    let size = 720u32;
    let row = u64::from(size) * 16 * wavetex_geometry::RASTER_BYTES_PER_SAMPLE;
    assert!(
        u64::from(size) * row > 2 * wavetex_render::RASTER_STRIP_BYTES,
        "the view takes several strips"
    );
    let small = f.cameras[2];
    let cam = Camera::look_at(
        size,
        size,
        small.fx * f64::from(size) / f64::from(small.width),
        small.center(),
        Point3::origin(),
        Vector3::y(),
    );
    let light = f.conditions[2].light;
    let r = f.view().render(&cam, &light, Some(120.0), &opts);
    let texels = f.view().texel_values(&f.conditions[2], &opts);
    let want = render_texel_values(&f.mesh, &f.atlas, &cam, &texels, 4);
    assert!(want.alpha.iter().filter(|&&a| a > 0.0).count() > 100_000);
    assert_eq!(r, want);
}

/// The captured conditions' shading kept across renderings gives the same images, bit for bit,
/// under moved lights, with the texels a view sees alone or all of them; asked with other
/// shadow parameters than it first saw, it steps aside (same images again).
#[test]
fn the_captured_shading_cache_renders_the_same_images() {
    let f = fixture(6, 2, 0.4);
    let cache = wavetex_render::CapturedShading::new();
    let cached = ModelView {
        captured: Some(&cache),
        ..f.view()
    };
    let lights = [
        Light::Point {
            position: Point3::new(1.0, 4.0, -1.0),
            intensity: [20.0, 18.0, 16.0],
        },
        Light::Point {
            position: Point3::new(-3.0, 1.0, 2.0),
            intensity: [15.0, 15.0, 15.0],
        },
    ];
    let mut relit = 0;
    for (i, deg) in [10.0, 75.0, 200.0, 75.0].into_iter().enumerate() {
        let (cam, _) = turntable(deg);
        let light = lights[i % 2];
        let cond = Condition {
            camera_center: cam.center(),
            light,
            turntable_deg: Some(deg),
        };
        relit += usize::from(!same_light_geometry(
            &f.conditions[1],
            &cond,
            &Point3::origin(),
        ));
        for resolution in [256, 300] {
            let opts = RenderOptions {
                shadow_resolution: resolution,
                samples_per_axis: 2,
                ..RenderOptions::default()
            };
            let want = f.view().render(&cam, &light, Some(deg), &opts);
            let got = cached.render(&cam, &light, Some(deg), &opts);
            assert_eq!(
                got.rgb, want.rgb,
                "{deg} degrees, shadow maps of {resolution}"
            );
            assert_eq!(got.alpha, want.alpha);
            let fast = cached.render_interactive(&cam, &light, Some(deg), &opts);
            let slow = f.view().render_interactive(&cam, &light, Some(deg), &opts);
            assert_eq!(fast.rgb, slow.rgb);
            assert_eq!(
                cached.texel_values(&cond, &opts),
                f.view().texel_values(&cond, &opts)
            );
        }
    }
    assert!(relit >= 3, "{relit} relit conditions");
}
