//! Mesh codec: exact topology and order (or the returned maps), bounded position error, sizes.

mod common;

use wavetex_codec::mesh::{decode_mesh, encode_mesh, MeshParams};

fn rotations_of(t: [u32; 3]) -> [[u32; 3]; 3] {
    [t, [t[1], t[2], t[0]], [t[2], t[0], t[1]]]
}

fn check(v: &[[f32; 3]], f: &[[u32; 3]], params: MeshParams) -> usize {
    let e = encode_mesh(v, f, &params).unwrap();
    let m = decode_mesh(&e.bytes).unwrap();
    assert_eq!(m, e.mesh, "decoder must reproduce the encoder's view");
    assert_eq!(m.positions.len(), v.len());
    assert_eq!(m.triangles.len(), f.len());
    if !params.reorder {
        assert_eq!(
            m.triangles, f,
            "triangle order and corner order must survive"
        );
        assert!(e
            .vertex_order
            .iter()
            .enumerate()
            .all(|(i, &o)| i as u32 == o));
    }
    // The maps explain the decoded mesh in terms of the input.
    let mut seen = vec![false; f.len()];
    for (i, t) in m.triangles.iter().enumerate() {
        let src = e.triangle_order[i] as usize;
        assert!(!seen[src]);
        seen[src] = true;
        let mapped = t.map(|x| e.vertex_order[x as usize]);
        assert!(
            rotations_of(f[src]).contains(&mapped),
            "triangle {i}: {mapped:?} vs {:?}",
            f[src]
        );
    }
    let mut ext = [0f32; 3];
    for (a, x) in ext.iter_mut().enumerate() {
        let lo = v.iter().map(|p| p[a]).fold(f32::INFINITY, f32::min);
        let hi = v.iter().map(|p| p[a]).fold(f32::NEG_INFINITY, f32::max);
        *x = hi - lo;
    }
    for (i, q) in m.positions.iter().enumerate() {
        let p = v[e.vertex_order[i] as usize];
        for a in 0..3 {
            let half = ext[a] / ((1u32 << params.position_bits) - 1) as f32 * 0.5;
            assert!((p[a] - q[a]).abs() <= half * 1.001 + 1e-6, "{p:?} vs {q:?}");
        }
    }
    e.bytes.len()
}

#[test]
fn grid_mesh_round_trip() {
    let (mut v, mut f) = common::grid_mesh(20);
    v.push([5.0, 5.0, 5.0]); // an unreferenced vertex
    f.push([3, 3, 4]); // a degenerate triangle
    f.push(f[10]); // a duplicate triangle
    for bits in [1u8, 8, 12, 16] {
        for reorder in [false, true] {
            check(
                &v,
                &f,
                MeshParams {
                    position_bits: bits,
                    reorder,
                },
            );
        }
    }
    assert!(encode_mesh(&v, &[[0, 1, 401]], &MeshParams::default()).is_err());
    assert!(encode_mesh(
        &v,
        &f,
        &MeshParams {
            position_bits: 17,
            reorder: true
        }
    )
    .is_err());
    assert!(encode_mesh(&[[f32::NAN, 0.0, 0.0]], &[], &MeshParams::default()).is_err());
    let empty = encode_mesh(&[], &[], &MeshParams::default()).unwrap();
    assert_eq!(decode_mesh(&empty.bytes).unwrap().positions.len(), 0);
}

#[test]
fn spot_mesh_bytes() {
    let Some((v, f)) = common::spot_mesh() else {
        return;
    };
    assert_eq!((v.len(), f.len()), (2930, 5856));
    for reorder in [true, false] {
        for bits in [10u8, 12, 14, 16] {
            let n = check(
                &v,
                &f,
                MeshParams {
                    position_bits: bits,
                    reorder,
                },
            );
            println!("spot mesh, reorder {reorder}, {bits}-bit positions: {n} bytes ({:.2} bytes/triangle)", n as f64 / f.len() as f64);
        }
    }
}
