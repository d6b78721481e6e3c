//! Shadow maps from point and directional lights.

mod common;

use nalgebra::{Point3, Unit, Vector3};
use wavetex_geometry::{Light, Mesh, ShadowMap, ShadowParams};

/// A unit sphere floating above a large floor quad at z = 0.
fn scene() -> Mesh {
    let s = common::uv_sphere(Point3::new(0.0, 0.0, 2.0), 1.0, 24, 12);
    let mut p = s.positions.clone();
    let o = p.len() as u32;
    p.extend([
        Point3::new(-6.0, -6.0, 0.0),
        Point3::new(6.0, -6.0, 0.0),
        Point3::new(6.0, 6.0, 0.0),
        Point3::new(-6.0, 6.0, 0.0),
    ]);
    let mut t = s.triangles.clone();
    t.push([o, o + 1, o + 2]);
    t.push([o, o + 2, o + 3]);
    Mesh::from_triangles(p, t).unwrap()
}

fn check(light: Light) {
    let mesh = scene();
    let map = ShadowMap::build(
        &mesh,
        &light,
        &ShadowParams {
            resolution: 512,
            ..Default::default()
        },
    );
    let up = Vector3::z();
    // directly under the sphere: shadowed; far out on the floor: lit
    assert!(!map.lit(&Point3::new(0.0, 0.0, 0.0), &up));
    assert!(!map.lit(&Point3::new(0.3, -0.2, 0.0), &up));
    assert!(map.lit(&Point3::new(4.0, 4.0, 0.0), &up));
    assert!(map.lit(&Point3::new(-4.5, 3.0, 0.0), &up));
    // top of the sphere is lit (no self-shadowing acne); the bottom faces away
    for k in 0..8 {
        let a = k as f64 * 0.7;
        let n = Vector3::new(0.3 * a.cos(), 0.3 * a.sin(), 1.0).normalize();
        let p = Point3::new(0.0, 0.0, 2.0) + n;
        assert!(map.lit(&p, &n), "sphere top point {k} unlit");
    }
    assert!(!map.lit(&Point3::new(0.0, 0.0, 1.0), &-up));
    // the floor facing away from the light is unlit
    assert!(!map.lit(&Point3::new(4.0, 4.0, 0.0), &-up));
}

#[test]
fn point_light_shadow() {
    check(Light::Point {
        position: Point3::new(0.0, 0.0, 10.0),
        intensity: [1.0; 3],
    });
}

#[test]
fn directional_light_shadow() {
    check(Light::Directional {
        direction: Unit::new_normalize(Vector3::new(0.0, 0.05, 1.0)),
        intensity: [1.0; 3],
    });
}

/// `ShadowMap::lit_points` answers every test as building the whole map and asking it does:
/// point lights near and far (and inside the scene's sphere), directional lights, back faces
/// culled or drawn, odd resolutions, points on the surfaces, in the air, behind the light and
/// outside the map, some left out by the mask.
#[test]
fn tests_at_the_points_alone_equal_the_whole_map() {
    use rand::{Rng, SeedableRng};
    let mesh = scene();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let mut points = Vec::new();
    let mut normals = Vec::new();
    for k in 0..4000 {
        let p = match k % 3 {
            // on the sphere (lit and self-shadowed sides)
            0 => {
                let d = Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                )
                .normalize();
                normals.push(d);
                Point3::new(0.0, 0.0, 2.0) + d
            }
            // on the floor, in and out of the shadow
            1 => {
                normals.push(Vector3::z());
                Point3::new(
                    rng.random_range(-7.0..7.0),
                    rng.random_range(-7.0..7.0),
                    0.0,
                )
            }
            // anywhere, any normal (also degenerate ones)
            _ => {
                normals.push(Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    [0.0, 1.0, -1.0][k % 4 % 3] * rng.random_range(0.0..1.0),
                ));
                Point3::new(
                    rng.random_range(-12.0..12.0),
                    rng.random_range(-12.0..12.0),
                    rng.random_range(-2.0..14.0),
                )
            }
        };
        points.push(p);
    }
    let only: Vec<bool> = (0..points.len()).map(|i| i % 5 != 0).collect();
    let lights = [
        Light::Point {
            position: Point3::new(0.5, -0.3, 10.0),
            intensity: [1.0; 3],
        },
        Light::Point {
            position: Point3::new(-3.0, 2.0, 4.0),
            intensity: [1.0; 3],
        },
        Light::Point {
            position: Point3::new(0.2, 0.1, 2.4),
            intensity: [1.0; 3],
        },
        Light::Directional {
            direction: Unit::new_normalize(Vector3::new(0.3, 0.05, 1.0)),
            intensity: [1.0; 3],
        },
    ];
    let (mut lit, mut unlit) = (0, 0);
    for light in &lights {
        for (resolution, cull) in [(512, false), (333, true), (1024, true), (65, false)] {
            let params = ShadowParams {
                resolution,
                cull_back_faces: cull,
                ..Default::default()
            };
            let map = ShadowMap::build(&mesh, light, &params);
            let whole: Vec<bool> = points
                .iter()
                .zip(&normals)
                .map(|(p, n)| map.lit(p, n))
                .collect();
            let alone = ShadowMap::lit_points(&mesh, light, &params, &points, &normals, None);
            assert_eq!(alone, whole, "{light:?} at {resolution}, cull {cull}");
            let masked =
                ShadowMap::lit_points(&mesh, light, &params, &points, &normals, Some(&only));
            for (i, (&m, &w)) in masked.iter().zip(&whole).enumerate() {
                assert_eq!(m, only[i] && w, "point {i}: {light:?} at {resolution}");
            }
            lit += whole.iter().filter(|&&l| l).count();
            unlit += whole.iter().filter(|&&l| !l).count();
        }
    }
    assert!(lit > 10_000 && unlit > 10_000, "{lit} lit, {unlit} unlit");
}
