//! Fresh-clone round trip (no `../shared`): a sphere with a smooth known texture is rendered into
//! several views through the geometry crate's sampling operator (dense ground-truth atlas, 4 x 4
//! coverage samples, constant background), unwrapped onto the default atlas, rendered back, and
//! compared.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Point3, Vector3};
use wavetex_capture::mask::object_masks;
use wavetex_capture::roundtrip::round_trip;
use wavetex_capture::spec::{Encoding, GainSource};
use wavetex_capture::{unwrap, Capture, ImageRgb, UnwrapMethod, UnwrapParams, View};
use wavetex_geometry::{
    rasterize, Atlas, AtlasParams, Camera, Light, Mesh, RasterParams, SampleMatrix,
};

const S: u32 = 48;
const BG: [f32; 3] = [0.05, 0.08, 0.1];

fn sphere(seg: u32, rings: u32) -> Mesh {
    let mut pos = Vec::new();
    for r in 0..=rings {
        let th = std::f64::consts::PI * f64::from(r) / f64::from(rings);
        for s in 0..seg {
            let ph = 2.0 * std::f64::consts::PI * f64::from(s) / f64::from(seg);
            pos.push(Point3::new(
                th.sin() * ph.cos(),
                th.cos(),
                th.sin() * ph.sin(),
            ));
        }
    }
    let mut tris = Vec::new();
    for r in 0..rings {
        for s in 0..seg {
            let a = r * seg + s;
            let b = r * seg + (s + 1) % seg;
            let c = a + seg;
            let d = b + seg;
            // Outward winding (counter-clockwise seen from outside).
            tris.push([a, b, d]);
            tris.push([a, d, c]);
        }
    }
    Mesh::from_triangles(pos, tris).unwrap()
}

fn texture(p: &Point3<f64>) -> [f32; 3] {
    let v = 0.35 + 0.2 * (3.0 * p.x).sin() * (2.0 * p.y).cos();
    [
        v as f32,
        (0.3 + 0.15 * p.z) as f32,
        (0.25 + 0.1 * (4.0 * p.y).sin()) as f32,
    ]
}

fn synthetic_capture() -> Capture {
    let mesh = sphere(24, 12);
    let cams: Vec<Camera> = (0..8)
        .map(|k| {
            let a = f64::from(k) * std::f64::consts::PI / 4.0;
            Camera::look_at(
                S,
                S,
                60.0,
                Point3::new(4.0 * a.sin(), 1.0, 4.0 * a.cos()),
                Point3::origin(),
                Vector3::y(),
            )
        })
        .collect();
    let truth_atlas = Atlas::build(
        &mesh,
        &cams,
        &AtlasParams {
            patch_size: Some(12),
            ..AtlasParams::default()
        },
    );
    let truth: Vec<[f32; 3]> = truth_atlas.texel_positions().iter().map(texture).collect();
    let views = cams
        .iter()
        .enumerate()
        .map(|(k, cam)| {
            let raster = rasterize(
                &mesh,
                cam,
                &RasterParams {
                    samples_per_axis: 4,
                    ..RasterParams::default()
                },
            );
            let a = SampleMatrix::build(&truth_atlas, &raster);
            let mut img = ImageRgb::new(S, S);
            a.apply(&truth, &mut img.data);
            for (p, o) in img.data.iter_mut().enumerate() {
                for c in 0..3 {
                    o[c] += (1.0 - a.coverage(p)) * BG[c];
                }
            }
            let mut filtered = img.clone();
            for p in &mut filtered.data {
                *p = p.map(|v| 0.5 * v);
            }
            View {
                name: format!("{k:03}"),
                camera: *cam,
                light: Light::Point {
                    position: Point3::new(0.0, 3.0, 3.0),
                    intensity: [1.0; 3],
                },
                turntable_deg: None,
                unfiltered: img,
                separation: wavetex_capture::spec::SeparationKind::Circular,
                filtered: Some(filtered),
                parallel: None,
                unfiltered_path: std::path::PathBuf::new(),
                source: Default::default(),
            }
        })
        .collect();
    Capture {
        source: std::path::PathBuf::from("/nonexistent-synthetic-capture"),
        encoding: Encoding::Linear,
        mesh,
        gain: [2.0; 3],
        gain_source: GainSource::Given([2.0; 3]),
        background: BG,
        separation: wavetex_capture::spec::SeparationKind::Circular,
        analyzer_deg: 0.0,
        views,
        warnings: Vec::new(),
        root: None,
        max_view_work_bytes: u64::MAX,
        max_texel_view_bytes: u64::MAX,
        texel_view_room: String::new(),
    }
}

#[test]
fn sphere_round_trip_is_tight_and_least_squares_beats_bilinear() {
    let cap = synthetic_capture();
    let ls = unwrap(&cap, &UnwrapParams::default()).expect("unwrap");
    let masks = object_masks(&cap).unwrap();
    let rt_ls = round_trip(&cap, &ls, &masks).expect("round trip");
    let bl = unwrap(
        &cap,
        &UnwrapParams {
            method: UnwrapMethod::Bilinear,
            ..UnwrapParams::default()
        },
    )
    .expect("unwrap");
    let rt_bl = round_trip(&cap, &bl, &masks).expect("round trip");
    println!(
        "synthetic sphere: LS rmse {:.3}, bilinear rmse {:.3} (8-bit sRGB), texels/object px {:.2}, observed {:.3}",
        rt_ls.rmse_srgb8, rt_bl.rmse_srgb8, rt_ls.texels_per_object_pixel, ls.observed_fraction()
    );
    assert!(
        rt_ls.mean_object_pixels > 500.0,
        "{}",
        rt_ls.mean_object_pixels
    );
    assert!(
        rt_ls.rmse_srgb8 <= 2.5,
        "LS round trip {}",
        rt_ls.rmse_srgb8
    );
    assert!(
        rt_ls.rmse_srgb8 < rt_bl.rmse_srgb8,
        "LS {} vs bilinear {}",
        rt_ls.rmse_srgb8,
        rt_bl.rmse_srgb8
    );
    // Silhouette pixels fitted over the declared background (the default) reproduce the views
    // better than leaving them out of the fit, although the excluded fit's round trip is
    // composited over the photographs themselves there. The margin shrinks as the atlas gets
    // denser (more texels per silhouette pixel for the plain solve): 25% at 0.67 texels per
    // footprint pixel (measured 0.78 against 1.15), some at the default density (0.94 against 0.98).
    for (tpp, margin) in [(None, 1.0), (Some(0.67), 0.75)] {
        let at = |silhouette| {
            let mut p = UnwrapParams {
                silhouette,
                ..UnwrapParams::default()
            };
            if let Some(t) = tpp {
                p.atlas.texels_per_pixel = t;
            }
            round_trip(&cap, &unwrap(&cap, &p).expect("unwrap"), &masks)
                .expect("round trip")
                .rmse_srgb8
        };
        let declared = at(wavetex_capture::Silhouette::CaptureBackground);
        let excluded = at(wavetex_capture::Silhouette::Exclude);
        println!("density {tpp:?}: declared background {declared:.3}, excluded silhouettes {excluded:.3}");
        assert!(
            declared < margin * excluded,
            "density {tpp:?}: declared background {declared} vs excluded silhouettes {excluded}"
        );
    }
    // A convex sphere seen from 8 directions around it: roughly 35-60% of texel-views observed.
    let f = ls.observed_fraction();
    assert!(f > 0.2 && f < 0.7, "observed fraction {f}");
    // Filtered = unfiltered / gain exactly, so the specular part vanishes where observed.
    for (s, &w) in ls.specular.data.iter().zip(&ls.weight) {
        if w > 0.0 {
            assert!(s.iter().all(|v| v.abs() <= 1e-6), "{s:?}");
        } else {
            assert_eq!(*s, [0.0; 3]);
        }
    }
    assert_eq!(ls.negative_specular_fraction(), 0.0);
    // The unwrapped values estimate the true texture at observed texels: the least-squares values
    // are no worse than the plain bilinear samples (which sample the true rendering
    // directly), while re-rendering much better.
    let texel_rms = |u: &wavetex_capture::Unwrapped| {
        let (mut se, mut n) = (0.0f64, 0usize);
        for t in 0..u.atlas.texel_count {
            if !u.atlas.is_texel_used(t) {
                continue;
            }
            let want = texture(&u.atlas.texel_position(t));
            for v in 0..u.n_views {
                if u.weight_at(v, t) > 0.0 {
                    let got = u.unfiltered.get(v, t);
                    for c in 0..3 {
                        se += f64::from(got[c] - want[c]).powi(2);
                    }
                    n += 3;
                }
            }
        }
        (se / n as f64).sqrt()
    };
    let (e_ls, e_bl) = (texel_rms(&ls), texel_rms(&bl));
    println!("texel RMS error vs truth (linear): LS {e_ls:.4}, bilinear {e_bl:.4}");
    // Both include texels next to the silhouette, whose pixels mix in the background.
    assert!(e_ls < 0.1, "LS texel rms {e_ls}");
    assert!(
        e_ls <= 1.05 * e_bl,
        "LS texel rms {e_ls} vs bilinear {e_bl}"
    );
}

#[test]
fn unwrap_is_deterministic_across_thread_counts() {
    let cap = synthetic_capture();
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| unwrap(&cap, &UnwrapParams::default()).expect("unwrap"))
    };
    let a = run(1);
    let b = run(3);
    assert_eq!(a.unfiltered.data, b.unfiltered.data);
    assert_eq!(a.diffuse.data, b.diffuse.data);
    assert_eq!(a.weight, b.weight);
}

#[test]
fn texel_views_are_view_major_with_their_weights() {
    let cap = synthetic_capture();
    let u = unwrap(&cap, &UnwrapParams::default()).expect("unwrap");
    let nt = u.atlas.texel_count;
    for seq in [&u.unfiltered, &u.diffuse, &u.specular] {
        assert_eq!((seq.n_views, seq.n_texels), (u.n_views, nt));
        assert_eq!(seq.data.len(), u.n_views * nt);
        for v in 0..u.n_views {
            assert_eq!(seq.view(v), &seq.data[v * nt..(v + 1) * nt]);
        }
    }
    assert_eq!(u.weight.len(), u.n_views * nt);
    for v in 0..u.n_views {
        for t in 0..nt {
            assert_eq!(u.weight_at(v, t), u.weight[v * nt + t]);
            if !u.atlas.is_texel_used(t) {
                assert_eq!(u.weight_at(v, t), 0.0, "unused texel {t} observed");
            }
        }
    }
    // The specular part is the unfiltered minus the diffuse, element by element.
    for ((s, d), f) in u
        .specular
        .data
        .iter()
        .zip(&u.diffuse.data)
        .zip(&u.unfiltered.data)
    {
        for c in 0..3 {
            assert!((s[c] - (f[c] - d[c])).abs() <= 1e-6 * (1.0 + f[c].abs()));
        }
    }
}
