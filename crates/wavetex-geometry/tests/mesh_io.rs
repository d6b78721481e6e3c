//! Mesh loading (OBJ, PLY ASCII and binary), cleaning and bad input.

mod common;

use std::io::Write;
use std::path::Path;

use nalgebra::Point3;
use wavetex_geometry::{GeometryError, Mesh};

fn write(dir: &Path, name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::File::create(&p).unwrap().write_all(bytes).unwrap();
    p
}

const QUAD_OBJ: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nf 1 2 3 4\nf 2 5 5\nf 1 2 5\n";

#[test]
fn obj_fan_triangulation_and_degenerates() {
    let dir = tempfile::tempdir().unwrap();
    let m = Mesh::load(&write(dir.path(), "q.obj", QUAD_OBJ.as_bytes())).unwrap();
    // quad -> 2 triangles; "2 5 5" repeated index dropped; "1 2 5" collinear (zero area) dropped
    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(m.dropped_degenerate, 2);
    for n in &m.normals[..4] {
        assert!((n - nalgebra::Vector3::z()).norm() < 1e-12);
    }
    assert!((m.triangle_area(0) - 0.5).abs() < 1e-12);
    assert_eq!(
        m.triangle_neighbors(),
        vec![[u32::MAX, 1, u32::MAX], [u32::MAX, u32::MAX, 0]]
    );
    let (c, r) = m.bounding_sphere();
    assert!((c - Point3::new(0.5, 0.5, 0.0)).norm() < 1e-12 && (r - 0.5f64.sqrt()).abs() < 1e-12);
}

fn ply_ascii() -> String {
    "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty double z\n\
     element face 1\nproperty list uchar int vertex_indices\nend_header\n\
     0 0 0\n1 0 0\n1 1 0\n0 1 0.5\n4 0 1 2 3\n"
        .to_string()
}

fn ply_binary(vertex_count: u32, truncate: bool) -> Vec<u8> {
    let mut b = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {vertex_count}\nproperty float x\nproperty float y\nproperty float z\n\
         element face 2\nproperty list uchar uint vertex_indices\nend_header\n"
    )
    .into_bytes();
    let verts: [[f32; 3]; 4] = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    for v in verts {
        for c in v {
            b.extend_from_slice(&c.to_le_bytes());
        }
    }
    for f in [[0u32, 1, 2], [0, 2, 3]] {
        b.push(3);
        for i in f {
            b.extend_from_slice(&i.to_le_bytes());
        }
    }
    if truncate {
        b.truncate(b.len() - 5);
    }
    b
}

#[test]
fn ply_ascii_and_binary() {
    let dir = tempfile::tempdir().unwrap();
    let a = Mesh::load(&write(dir.path(), "a.ply", ply_ascii().as_bytes())).unwrap();
    assert_eq!(a.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(a.positions[3], Point3::new(0.0, 1.0, 0.5));
    let b = Mesh::load(&write(dir.path(), "b.PLY", &ply_binary(4, false))).unwrap();
    assert_eq!(b.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(b.dropped_degenerate, 0);
}

#[test]
fn bad_meshes_give_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    type Check = fn(&GeometryError) -> bool;
    let cases: Vec<(&str, Vec<u8>, Check)> = vec![
        ("missing.obj", vec![], |e| {
            matches!(e, GeometryError::Io { .. })
        }),
        ("mesh.stl", b"solid".to_vec(), |e| {
            matches!(e, GeometryError::Unsupported { .. })
        }),
        (
            "range.obj",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n".to_vec(),
            |e| {
                matches!(
                    e,
                    GeometryError::Decode { .. } | GeometryError::InvalidMesh { .. }
                )
            },
        ),
        (
            "nan.obj",
            b"v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n".to_vec(),
            |e| {
                matches!(
                    e,
                    GeometryError::InvalidMesh { .. } | GeometryError::Decode { .. }
                )
            },
        ),
        (
            "flat.obj",
            b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n".to_vec(),
            |e| matches!(e, GeometryError::InvalidMesh { message, .. } if message.contains("no valid triangle")),
        ),
        ("empty.obj", b"# nothing\n".to_vec(), |e| {
            matches!(e, GeometryError::InvalidMesh { .. })
        }),
        ("garbage.ply", b"not a ply at all".to_vec(), |e| {
            matches!(e, GeometryError::Decode { .. })
        }),
        ("trunc.ply", ply_binary(4, true), |e| {
            matches!(e, GeometryError::Decode { .. })
        }),
        ("huge.ply", ply_binary(40_000_000, false), |e| {
            matches!(
                e,
                GeometryError::Decode { .. } | GeometryError::Limit { .. }
            )
        }),
        (
            "neg.ply",
            ply_ascii().replace("4 0 1 2 3", "3 0 1 -2").into_bytes(),
            |e| matches!(e, GeometryError::InvalidMesh { .. }),
        ),
        (
            "oob.ply",
            ply_ascii().replace("4 0 1 2 3", "3 0 1 7").into_bytes(),
            |e| matches!(e, GeometryError::InvalidMesh { message, .. } if message.contains("vertex 7")),
        ),
    ];
    for (name, bytes, check) in cases {
        let path = if name == "missing.obj" {
            d.join(name)
        } else {
            write(d, name, &bytes)
        };
        let err = Mesh::load(&path).expect_err(name);
        assert!(check(&err), "{name}: unexpected error {err:?}");
        assert!(
            err.to_string().contains(name),
            "{name}: message {err} lacks the file"
        );
    }
    // in-memory construction shares the cleaning
    let e = Mesh::from_triangles(vec![Point3::origin()], vec![[0, 0, 0]]).unwrap_err();
    assert!(matches!(e, GeometryError::InvalidMesh { .. }));
}

#[test]
fn smooth_normals_on_sphere_point_outward() {
    let s = common::uv_sphere(Point3::new(1.0, 2.0, 3.0), 2.0, 16, 8);
    for (p, n) in s.positions.iter().zip(&s.normals) {
        let radial = (p - Point3::new(1.0, 2.0, 3.0)).normalize();
        assert!((n.norm() - 1.0).abs() < 1e-12);
        assert!(n.dot(&radial) > 0.98);
    }
    // closed mesh: every edge has a neighbour, and neighbour relations are mutual
    let nb = s.triangle_neighbors();
    for (t, e) in nb.iter().enumerate() {
        for &n in e {
            assert_ne!(n, u32::MAX);
            assert!(nb[n as usize].contains(&(t as u32)));
        }
    }
}

#[test]
fn a_face_over_the_corner_limit_is_refused_with_the_limit() {
    use wavetex_geometry::mesh::MeshLoadParams;
    let dir = tempfile::tempdir().unwrap();
    // One polygon of 2,000 corners on a circle (a valid fan below the limit, refused above it).
    let n = 2000;
    let mut obj = String::new();
    for k in 0..n {
        let a = k as f64 / n as f64 * std::f64::consts::TAU;
        obj.push_str(&format!("v {} {} 0\n", a.cos(), a.sin()));
    }
    obj.push('f');
    for k in 1..=n {
        obj.push_str(&format!(" {k}"));
    }
    obj.push('\n');
    let p = write(dir.path(), "disc.obj", obj.as_bytes());
    let e = Mesh::load(&p).unwrap_err();
    assert!(matches!(e, GeometryError::Limit { .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("face 0 has 2000 vertices") && msg.contains("1024"),
        "{msg}"
    );
    let wide = MeshLoadParams {
        max_face_vertices: n,
        ..MeshLoadParams::default()
    };
    let m = Mesh::load_with(&p, &wide).unwrap();
    assert_eq!(m.triangles.len() + m.dropped_degenerate, n - 2);
}

#[test]
fn only_regular_files_under_the_cap_are_read() {
    use wavetex_geometry::mesh::MeshLoadParams;
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "q.obj", QUAD_OBJ.as_bytes());
    let small = MeshLoadParams {
        max_file_bytes: 10,
        ..MeshLoadParams::default()
    };
    let e = Mesh::load_with(&p, &small).unwrap_err();
    assert!(matches!(e, GeometryError::Limit { .. }), "{e}");
    assert!(e.to_string().contains("cap of 10 bytes"), "{e}");
    #[cfg(unix)]
    {
        let z = dir.path().join("zero.obj");
        std::os::unix::fs::symlink("/dev/zero", &z).unwrap();
        let e = Mesh::load(&z).unwrap_err().to_string();
        assert!(e.contains("not a regular file (a character device)"), "{e}");
    }
    std::fs::create_dir(dir.path().join("d.ply")).unwrap();
    let e = Mesh::load(&dir.path().join("d.ply"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("not a regular file (a folder)"), "{e}");
}

/// Mesh files that fuzzing (`fuzz/`, AFL++ target `afl_obj` / `afl_ply`) found to crash a reader,
/// kept in `tests/regression/`: each loads without a panic. `tobj-vt-overflow.obj` and
/// `tobj-vn-overflow.obj` made tobj overflow an index multiplication (texture coordinate, normal),
/// which panics where overflow checks are on (debug builds, as CI tests): there each must be a
/// clean error naming the file.
#[test]
fn fuzz_regression_inputs() {
    let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/regression"));
    let mut files: Vec<std::path::PathBuf> = std::fs::read_dir(dir)
        .expect("tests/regression")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "obj" || x == "ply"))
        .collect();
    files.sort();
    assert!(
        !files.is_empty(),
        "no regression inputs in {}",
        dir.display()
    );
    for f in &files {
        let res = std::panic::catch_unwind(|| Mesh::load(f))
            .unwrap_or_else(|_| panic!("{}: Mesh::load panicked", f.display()));
        if cfg!(debug_assertions) {
            let e = res.expect_err("a crashing input loaded");
            let msg = e.to_string();
            assert!(
                matches!(e, GeometryError::Decode { .. }) && msg.contains(&f.display().to_string()),
                "{}: {msg}",
                f.display()
            );
        }
    }
}
