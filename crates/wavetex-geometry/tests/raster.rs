//! Camera, projection and rasterizer tests on self-made meshes.

mod common;

use common::{cube, uv_sphere};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wavetex_geometry::{
    coverage_counts, is_visible, rasterize, Camera, CameraError, Mesh, RasterParams, RasterStrips,
};

const IDENTITY: [[f64; 4]; 4] = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
];

fn close(a: f64, b: f64, abs: f64, rel: f64) -> bool {
    (a - b).abs() <= abs + rel * b.abs()
}

fn front_camera(size: u32, f: f64, dist: f64) -> Camera {
    Camera::look_at(
        size,
        size,
        f,
        Point3::new(0.0, 0.0, dist),
        Point3::origin(),
        Vector3::y(),
    )
}

#[test]
fn projection_of_known_points() {
    let mut m = IDENTITY;
    m[0][3] = 0.5; // camera sees world shifted by +0.5 in x
    m[2][3] = 2.0;
    let cam = Camera::new(64, 48, 100.0, 120.0, 31.5, 23.5, m).unwrap();
    let (u, v, z) = cam.project(&Point3::new(0.5, -1.0, 8.0)).unwrap();
    assert!(close(u, 100.0 * 1.0 / 10.0 + 31.5, 1e-12, 1e-12));
    assert!(close(v, -120.0 / 10.0 + 23.5, 1e-12, 1e-12));
    assert!(close(z, 10.0, 1e-12, 1e-12));
    assert!(cam.project(&Point3::new(0.0, 0.0, -3.0)).is_none());
    // the ray through a projected point passes through it
    let p = Point3::new(0.3, 0.2, 1.0);
    let (u, v, _) = cam.project(&p).unwrap();
    let d = cam.ray_direction(u, v);
    let to_p = (p - cam.center()).normalize();
    assert!((d.into_inner() - to_p).norm() < 1e-12);
    // a rotated camera: 90 degrees about y
    let r = [
        [0.0, 0.0, -1.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [1.0, 0.0, 0.0, 5.0],
        [0.0, 0.0, 0.0, 1.0],
    ];
    let cam = Camera::new(10, 10, 10.0, 10.0, 4.5, 4.5, r).unwrap();
    let c = cam.to_camera(&Point3::new(1.0, 2.0, 3.0));
    assert!((c - Point3::new(-3.0, 2.0, 6.0)).norm() < 1e-12);
    assert!((cam.center() - Point3::new(-5.0, 0.0, 0.0)).norm() < 1e-12);
}

#[test]
fn camera_validation_names_the_field() {
    let ok = |w, h, fx, fy, cx, cy, m| Camera::new(w, h, fx, fy, cx, cy, m);
    assert_eq!(
        ok(0, 4, 1.0, 1.0, 0.0, 0.0, IDENTITY).unwrap_err().field(),
        "width"
    );
    assert_eq!(
        ok(4, 0, 1.0, 1.0, 0.0, 0.0, IDENTITY).unwrap_err().field(),
        "height"
    );
    assert_eq!(
        ok(4, 4, 0.0, 1.0, 0.0, 0.0, IDENTITY).unwrap_err(),
        CameraError::NonPositiveFocal {
            field: "fx",
            value: 0.0
        }
    );
    assert_eq!(
        ok(4, 4, 1.0, -2.0, 0.0, 0.0, IDENTITY).unwrap_err().field(),
        "fy"
    );
    assert_eq!(
        ok(4, 4, 1.0, 1.0, f64::NAN, 0.0, IDENTITY)
            .unwrap_err()
            .field(),
        "cx"
    );
    let mut m = IDENTITY;
    m[1][3] = f64::INFINITY;
    assert_eq!(
        ok(4, 4, 1.0, 1.0, 0.0, 0.0, m).unwrap_err(),
        CameraError::NonFinite {
            field: "world_to_camera"
        }
    );
    let mut m = IDENTITY;
    m[0][0] = 1.001; // scaled
    assert!(matches!(
        ok(4, 4, 1.0, 1.0, 0.0, 0.0, m),
        Err(CameraError::NotRigid { .. })
    ));
    let mut m = IDENTITY;
    m[2][2] = -1.0; // reflection
    assert!(matches!(
        ok(4, 4, 1.0, 1.0, 0.0, 0.0, m),
        Err(CameraError::NotRigid { .. })
    ));
    let mut m = IDENTITY;
    m[3][0] = 0.1;
    assert_eq!(
        ok(4, 4, 1.0, 1.0, 0.0, 0.0, m).unwrap_err().field(),
        "world_to_camera"
    );
}

#[test]
fn sphere_silhouette_area_matches_disc() {
    let r = 1.0;
    let d = 4.0;
    let f = 200.0;
    let sphere = uv_sphere(Point3::origin(), r, 128, 64);
    let cam = front_camera(128, f, d);
    let raster = rasterize(
        &sphere,
        &cam,
        &RasterParams {
            samples_per_axis: 4,
            ..Default::default()
        },
    );
    let area: f64 = (0..128)
        .flat_map(|y| (0..128).map(move |x| (x, y)))
        .map(|(x, y)| raster.coverage(x, y) as f64)
        .sum();
    // silhouette of a sphere seen on axis: a disc of radius f r / sqrt(d^2 - r^2)
    let rad = f * r / (d * d - r * r).sqrt();
    let disc = std::f64::consts::PI * rad * rad;
    assert!(
        close(area, disc, 2.0, 0.01),
        "silhouette area {area:.1} vs disc {disc:.1}"
    );
}

#[test]
fn barycentrics_interpolate_positions_back() {
    let sphere = uv_sphere(Point3::new(0.1, -0.2, 0.0), 0.8, 24, 12);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..3 {
        let eye = Point3::new(
            rng.random_range(-3.0..3.0),
            rng.random_range(-3.0..3.0),
            rng.random_range(2.0..4.0),
        );
        let cam = Camera::look_at(48, 40, 60.0, eye, Point3::origin(), Vector3::y());
        let raster = rasterize(
            &sphere,
            &cam,
            &RasterParams {
                samples_per_axis: 2,
                ..Default::default()
            },
        );
        let mut hits = 0;
        for y in 0..40 {
            for x in 0..48 {
                for (k, s) in raster.samples(x, y).enumerate() {
                    if !s.is_hit() {
                        continue;
                    }
                    hits += 1;
                    let b = s.bary.map(|v| v as f64);
                    assert!(b.iter().all(|&v| v >= -1e-6) && close(b.iter().sum(), 1.0, 1e-5, 0.0));
                    let p = sphere.point_at(s.tri as usize, b);
                    let (u, v, z) = cam.project(&p).unwrap();
                    let (su, sv) = raster.sample_position(x, y, k as u32 % 2, k as u32 / 2);
                    assert!(
                        close(u, su, 1e-3, 0.0) && close(v, sv, 1e-3, 0.0),
                        "({u},{v}) vs ({su},{sv})"
                    );
                    assert!(close(z, s.depth as f64, 1e-5, 1e-5));
                    assert!(s.front, "closed convex mesh: visible hits face the camera");
                }
            }
        }
        assert!(hits > 500);
    }
}

#[test]
fn closed_meshes_are_watertight() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let meshes = [
        uv_sphere(Point3::origin(), 1.0, 20, 10),
        cube(Point3::new(0.2, 0.0, -0.1), 0.7),
    ];
    for mesh in &meshes {
        for _ in 0..4 {
            let eye = Point3::new(
                rng.random_range(-4.0..4.0),
                rng.random_range(-4.0..4.0),
                rng.random_range(3.0..5.0),
            );
            let cam = Camera::look_at(40, 40, 50.0, eye, Point3::origin(), Vector3::y());
            let params = RasterParams {
                samples_per_axis: 3,
                ..Default::default()
            };
            let counts = coverage_counts(mesh, &cam, &params);
            let raster = rasterize(mesh, &cam, &params);
            let mut inside = 0;
            for (k, &c) in counts.iter().enumerate() {
                // every ray enters and leaves a closed mesh exactly once: never a hole or double hit
                assert!(c == 0 || c == 2, "sample {k} covered {c} times");
                assert_eq!(c == 2, raster.triangles()[k] != u32::MAX);
                inside += (c == 2) as usize;
            }
            assert!(inside > 100);
        }
    }
}

#[test]
fn vertices_on_sample_centres_are_covered_once() {
    // planar grid whose vertices project exactly onto pixel centres (many exact edge/vertex ties)
    let n = 8;
    let mut p = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            p.push(Point3::new(i as f64 - 4.0, j as f64 - 4.0, 0.0));
        }
    }
    let id = |i: u32, j: u32| j * (n + 1) + i;
    let mut t = Vec::new();
    for j in 0..n {
        for i in 0..n {
            if (i + j) % 2 == 0 {
                t.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                t.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            } else {
                t.push([id(i, j), id(i + 1, j), id(i, j + 1)]);
                t.push([id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
    }
    let mesh = Mesh::from_triangles(p, t).unwrap();
    // camera at z = 10 looking down -z, one world unit = 2 pixels, centre at pixel 15
    let m = [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, -1.0, 0.0, 0.0],
        [0.0, 0.0, -1.0, 10.0],
        [0.0, 0.0, 0.0, 1.0],
    ];
    let cam = Camera::new(31, 31, 20.0, 20.0, 15.0, 15.0, m).unwrap();
    let counts = coverage_counts(&mesh, &cam, &RasterParams::default());
    for y in 0..31u32 {
        for x in 0..31u32 {
            let c = counts[(y * 31 + x) as usize];
            let interior = (8..23).contains(&x) && (8..23).contains(&y);
            if interior {
                assert_eq!(c, 1, "pixel ({x},{y}) covered {c} times");
            }
            assert!(c <= 1);
            if !(7..=23).contains(&x) || !(7..=23).contains(&y) {
                assert_eq!(c, 0);
            }
        }
    }
}

#[test]
fn occlusion_and_facing() {
    let front = cube(Point3::new(0.0, 0.0, 1.0), 0.5);
    let back = cube(Point3::new(0.0, 0.0, -2.0), 0.3);
    let mut p = front.positions.clone();
    let off = p.len() as u32;
    p.extend(back.positions.iter());
    let mut t = front.triangles.clone();
    t.extend(back.triangles.iter().map(|tr| tr.map(|v| v + off)));
    let mesh = Mesh::from_triangles(p, t).unwrap();
    let cam = front_camera(64, 80.0, 6.0);
    let raster = rasterize(&mesh, &cam, &RasterParams::default());
    let z = Vector3::z();
    // front face of the near cube: visible; its back face: faces away; hidden cube: occluded
    assert!(is_visible(
        &raster,
        &cam,
        &Point3::new(0.1, 0.1, 1.5),
        &z,
        1e-3
    ));
    assert!(!is_visible(
        &raster,
        &cam,
        &Point3::new(0.1, 0.1, 0.5),
        &-z,
        1e-3
    ));
    assert!(!is_visible(
        &raster,
        &cam,
        &Point3::new(0.0, 0.0, -1.7),
        &z,
        1e-3
    ));
    // outside the image
    assert!(!is_visible(
        &raster,
        &cam,
        &Point3::new(30.0, 0.0, 1.5),
        &z,
        1e-3
    ));
    assert_eq!(
        raster.depth_at_center(32, 32).map(|d| (d * 1e4).round()),
        Some(45000.0)
    );
}

#[test]
fn rasterization_is_deterministic_across_thread_counts() {
    let sphere = uv_sphere(Point3::origin(), 1.0, 32, 16);
    let cam = front_camera(96, 120.0, 3.5);
    let params = RasterParams {
        samples_per_axis: 2,
        ..Default::default()
    };
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| rasterize(&sphere, &cam, &params));
    let many = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap()
        .install(|| rasterize(&sphere, &cam, &params));
    assert_eq!(one, many);
}

#[test]
fn near_plane_clipping() {
    // the camera sits inside a big cube: every ray hits a wall, triangles straddle the near plane
    let mesh = cube(Point3::origin(), 2.0);
    let cam = Camera::look_at(
        32,
        32,
        16.0,
        Point3::new(0.3, 0.2, 0.1),
        Point3::new(1.0, 0.5, 3.0),
        Vector3::y(),
    );
    let raster = rasterize(&mesh, &cam, &RasterParams::default());
    for y in 0..32 {
        for x in 0..32 {
            assert!(raster.hit_center(x, y), "hole at ({x},{y})");
            let s = raster.samples(x, y).next().unwrap();
            assert!(!s.front, "seen from inside, walls are back faces");
        }
    }
}

#[test]
fn depth_only_rasterization_is_bit_identical() {
    let mut rng = ChaCha8Rng::seed_from_u64(29);
    let meshes = [
        uv_sphere(Point3::origin(), 1.0, 24, 12),
        cube(Point3::new(0.2, 0.0, -0.1), 0.7),
    ];
    for mesh in &meshes {
        for n in [1, 2, 3] {
            let eye = Point3::new(
                rng.random_range(-4.0..4.0),
                rng.random_range(-4.0..4.0),
                rng.random_range(2.0..5.0),
            );
            let cam = Camera::look_at(53, 41, 45.0, eye, Point3::origin(), Vector3::y());
            let params = RasterParams {
                samples_per_axis: n,
                ..Default::default()
            };
            let full = rasterize(mesh, &cam, &params);
            let depth = wavetex_geometry::rasterize_depth(mesh, &cam, &params);
            assert_eq!(depth.len(), full.depths().len());
            assert!(depth.iter().any(|d| d.is_finite()), "nothing drawn");
            for (a, b) in depth.iter().zip(full.depths()) {
                assert_eq!(a.to_bits(), b.to_bits());
            }
        }
    }
}

/// A raster made a strip at a time has, row for row, the samples of the whole raster: for strip
/// heights of one band, several bands and the whole image, and images whose height is not a
/// multiple of a band.
#[test]
fn strips_have_the_whole_rasters_samples() {
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let mesh = uv_sphere(Point3::origin(), 1.0, 24, 12);
    for (w, h, n) in [(53u32, 41u32, 2u32), (40, 64, 1), (37, 90, 3)] {
        let eye = Point3::new(
            rng.random_range(-2.0..2.0),
            rng.random_range(-2.0..2.0),
            rng.random_range(2.5..4.0),
        );
        let cam = Camera::look_at(w, h, 45.0, eye, Point3::origin(), Vector3::y());
        let params = RasterParams {
            samples_per_axis: n,
            ..Default::default()
        };
        let full = rasterize(&mesh, &cam, &params);
        let row_bytes = u64::from(w * n * n) * wavetex_geometry::RASTER_BYTES_PER_SAMPLE;
        for rows in [16u64, 48, 10_000] {
            let strips = RasterStrips::new(&mesh, &cam, &params, rows * row_bytes);
            let per = rows.min(u64::from(h).div_ceil(16) * 16) as u32;
            assert_eq!(strips.len(), h.div_ceil(per) as usize, "{w}x{h} by {rows}");
            let mut next = 0;
            for i in 0..strips.len() {
                let (first, r) = strips.strip(i);
                assert_eq!(first, next);
                assert_eq!((r.width(), r.samples_per_axis()), (w, n));
                for y in 0..r.height() {
                    for x in 0..w {
                        let a: Vec<_> = r.samples(x, y).collect();
                        let b: Vec<_> = full.samples(x, first + y).collect();
                        assert_eq!(a.len(), b.len());
                        for (s, t) in a.iter().zip(&b) {
                            assert_eq!(s.tri, t.tri, "pixel {x},{}", first + y);
                            assert_eq!(s.bary.map(f32::to_bits), t.bary.map(f32::to_bits));
                            assert_eq!(s.depth.to_bits(), t.depth.to_bits());
                            assert_eq!(s.front, t.front);
                        }
                    }
                }
                next = first + r.height();
            }
            assert_eq!(next, h, "the strips cover the image");
        }
    }
}
