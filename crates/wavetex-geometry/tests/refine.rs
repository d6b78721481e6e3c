//! PN refinement ([`wavetex_geometry::refine_pn`]): new points on the curved surface a coarse
//! mesh approximates, unchanged on flat parts and across creases, crack-free across seams,
//! deterministic.

use nalgebra::Point3;
use wavetex_geometry::{refine_pn, Mesh, RefineParams, MAX_REFINE_LEVELS};

mod common;

fn uv_sphere(rings: u32, segments: u32) -> Mesh {
    common::uv_sphere(Point3::origin(), 1.0, segments, rings)
}

fn radius_error(m: &Mesh, from: usize) -> f64 {
    m.positions[from..]
        .iter()
        .map(|q| (q.coords.norm() - 1.0).abs())
        .fold(0.0, f64::max)
}

#[test]
fn sphere_points_land_near_the_sphere_and_levels_converge() {
    let m = uv_sphere(8, 12);
    assert!(m.is_closed_outward());
    let n0 = m.positions.len();
    // Straight midpoints of this mesh lie up to 1 - cos(15 deg) = 0.034 inside.
    let one = refine_pn(&m, &RefineParams::default()).expect("refine");
    assert_eq!(one.triangles.len(), 4 * m.triangles.len());
    assert!(one.is_closed_outward());
    let e1 = radius_error(&one, n0);
    assert!(e1 < 0.006, "level 1: new points {e1} from the sphere");
    // The old vertices stay where they were.
    assert_eq!(&one.positions[..n0], &m.positions[..]);
    let two = refine_pn(
        &m,
        &RefineParams {
            levels: 2,
            ..RefineParams::default()
        },
    )
    .expect("refine");
    assert_eq!(two.triangles.len(), 16 * m.triangles.len());
    let e2 = radius_error(&two, one.positions.len());
    assert!(e2 < e1, "level 2: {e2} against {e1}");
    // Deterministic to the bit.
    let again = refine_pn(&m, &RefineParams::default()).expect("refine");
    assert_eq!(again.positions, one.positions);
    assert_eq!(again.triangles, one.triangles);
}

#[test]
fn flat_parts_and_creases_keep_straight_midpoints() {
    // A cube: every edge is a 90-degree crease, so every new point is an edge midpoint or a
    // diagonal's midpoint, on the cube's faces.
    let cube = common::cube(Point3::new(0.5, 0.5, 0.5), 0.5);
    assert!(cube.is_closed_outward());
    let r = refine_pn(&cube, &RefineParams::default()).expect("refine");
    for q in &r.positions {
        let on_face = [q.x, q.y, q.z]
            .iter()
            .any(|&c| c.abs() < 1e-12 || (c - 1.0).abs() < 1e-12);
        assert!(on_face, "{q:?} left the cube's faces");
        for c in [q.x, q.y, q.z] {
            assert!((-1e-12..=1.0 + 1e-12).contains(&c), "{q:?}");
        }
    }
    assert!(r.is_closed_outward());
}

#[test]
fn a_seam_gets_one_edge_point() {
    // Two triangles of a curved strip whose shared edge's vertices are duplicated (a texture
    // seam): both sides must get the same new point, so the refined surface has no crack.
    let p = vec![
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(1.0, 0.0, 0.2),
        Point3::new(0.0, 1.0, 0.2),
        Point3::new(1.0, 0.0, 0.2), // = 1
        Point3::new(0.0, 1.0, 0.2), // = 2
        Point3::new(1.0, 1.0, 0.0),
    ];
    let m = Mesh::from_triangles(p, vec![[0, 1, 2], [3, 5, 4]]).expect("strip");
    let r = refine_pn(&m, &RefineParams::default()).expect("refine");
    // 6 old vertices, and 5 distinct edges (the seam edge once).
    assert_eq!(r.positions.len(), 6 + 5);
}

#[test]
fn too_many_levels_are_refused() {
    let m = uv_sphere(4, 6);
    let err = refine_pn(
        &m,
        &RefineParams {
            levels: MAX_REFINE_LEVELS + 1,
            ..RefineParams::default()
        },
    )
    .unwrap_err();
    assert!(err.to_string().contains("refinement levels"), "{err}");
}
