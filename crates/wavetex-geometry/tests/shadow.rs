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
