//! Mesh codec: round trips on awkward topology (boundaries, holes, components, non-manifold
//! edges and vertices, degenerate and duplicate triangles), the maps back to the input, bounded
//! position error, errors on bad input and corrupt streams, and measured sizes.

mod common;

use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wavetex_codec::mesh::{decode_mesh, encode_mesh, MeshParams};
use wavetex_codec::CodecError;

type Mesh = common::Mesh;

fn rotations_of(t: [u32; 3]) -> [[u32; 3]; 3] {
    [t, [t[1], t[2], t[0]], [t[2], t[0], t[1]]]
}

fn params(bits: u8) -> MeshParams {
    MeshParams {
        position_bits: bits,
    }
}

/// Encodes, decodes and checks everything the contract promises; returns the stream length.
fn check(v: &[[f32; 3]], f: &[[u32; 3]], bits: u8) -> usize {
    let e = encode_mesh(v, f, &params(bits)).unwrap();
    let m = decode_mesh(&e.bytes).unwrap();
    assert_eq!(m, e.mesh, "decoder must reproduce the encoder's view");
    assert_eq!(m.positions.len(), v.len());
    assert_eq!(m.triangles.len(), f.len());
    // Deterministic: the same input gives the same bytes.
    assert_eq!(encode_mesh(v, f, &params(bits)).unwrap().bytes, e.bytes);
    // vertex_order is a permutation.
    let mut seen = vec![false; v.len()];
    for &o in &e.vertex_order {
        assert!(!seen[o as usize]);
        seen[o as usize] = true;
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
            let half = ext[a] / ((1u32 << bits) - 1) as f32 * 0.5;
            assert!((p[a] - q[a]).abs() <= half * 1.001 + 1e-6, "{p:?} vs {q:?}");
        }
    }
    e.bytes.len()
}

fn check_all_bits(m: &Mesh) {
    for bits in [1u8, 8, 12, 16] {
        check(&m.0, &m.1, bits);
    }
}

/// Appends `b` to `a` as a separate component, shifted by `dx`.
fn join(a: &Mesh, b: &Mesh, dx: f32) -> Mesh {
    let mut v = a.0.clone();
    let base = v.len() as u32;
    v.extend(b.0.iter().map(|p| [p[0] + dx, p[1], p[2]]));
    let mut f = a.1.clone();
    f.extend(b.1.iter().map(|t| t.map(|i| i + base)));
    (v, f)
}

#[test]
fn open_grid_with_boundary() {
    check_all_bits(&common::grid_mesh(20));
}

#[test]
fn grid_with_holes() {
    let (v, f) = common::grid_mesh(20);
    // Two holes: drop the triangles of two 3 x 3 blocks of quads.
    let n = 19;
    let f: Vec<[u32; 3]> = f
        .into_iter()
        .enumerate()
        .filter(|(i, _)| {
            let (q, r) = ((i / 2) / n, (i / 2) % n);
            !((4..7).contains(&q) && (4..7).contains(&r)
                || (12..15).contains(&q) && (10..13).contains(&r))
        })
        .map(|(_, t)| t)
        .collect();
    check_all_bits(&(v, f));
}

#[test]
fn several_components() {
    let g = common::grid_mesh(8);
    let s = common::synth_mesh("sphere");
    let t = common::synth_mesh("torus");
    let m = join(&join(&g, &s, 2.0), &t, 4.0);
    check_all_bits(&m);
    // Components in interleaved triangle order.
    let (v, mut f) = m;
    f.reverse();
    f.swap(0, 500);
    check(&v, &f, 12);
}

#[test]
fn non_manifold_edges_and_vertices() {
    let (mut v, mut f) = common::grid_mesh(10);
    // Three extra fins on interior edge (11, 12) and on boundary edge (0, 1).
    for (k, (a, b)) in [(11u32, 12u32), (12, 11), (0, 1)].into_iter().enumerate() {
        v.push([0.5, 0.5, 0.3 + k as f32 * 0.1]);
        f.push([a, b, v.len() as u32 - 1]);
    }
    // A bow-tie: a triangle touching the grid at one vertex only.
    v.push([2.0, 2.0, 0.0]);
    v.push([2.0, 2.5, 0.0]);
    f.push([99, v.len() as u32 - 2, v.len() as u32 - 1]);
    // A flipped triangle (inconsistent orientation against its neighbours).
    let t = f[40];
    f[40] = [t[0], t[2], t[1]];
    check_all_bits(&(v, f));
}

#[test]
fn degenerate_duplicate_and_unused() {
    let (mut v, mut f) = common::grid_mesh(12);
    v.push([5.0, 5.0, 5.0]); // unreferenced
    v.insert(0, [-1.0, 0.0, 0.0]); // unreferenced, first
    for t in f.iter_mut() {
        *t = t.map(|i| i + 1);
    }
    f.push([4, 4, 5]); // degenerate: two equal corners
    f.push([7, 7, 7]); // degenerate: a point
    f.push(f[10]); // duplicate
    let t = f[20];
    f.push([t[0], t[2], t[1]]); // the same triangle reversed
    check_all_bits(&(v, f));
}

#[test]
fn single_triangle_and_tiny_meshes() {
    let v = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    check_all_bits(&(v.clone(), vec![[0, 1, 2]]));
    check_all_bits(&(v.clone(), vec![[0, 1, 2], [0, 2, 1]]));
    check_all_bits(&(v.clone(), vec![[2, 2, 2]]));
    // All vertices at one point (empty extent on every axis).
    check_all_bits(&(vec![[3.0; 3]; 3], vec![[0, 1, 2]]));
}

#[test]
fn bad_input_gives_clear_errors() {
    let (v, f) = common::grid_mesh(5);
    let err = encode_mesh(&[], &[], &MeshParams::default()).unwrap_err();
    assert!(matches!(err, CodecError::InvalidInput { .. }), "{err}");
    assert!(err.to_string().contains("no triangles"), "{err}");
    let err = encode_mesh(&v, &[], &MeshParams::default()).unwrap_err();
    assert!(err.to_string().contains("no triangles"), "{err}");
    let err = encode_mesh(&v, &[[0, 1, 25]], &MeshParams::default()).unwrap_err();
    assert!(err.to_string().contains("triangle 0"), "{err}");
    for bits in [0u8, 17] {
        let err = encode_mesh(&v, &f, &params(bits)).unwrap_err();
        assert!(err.to_string().contains("position_bits"), "{err}");
    }
    let mut nan = v.clone();
    nan[3][1] = f32::NAN;
    let err = encode_mesh(&nan, &f, &MeshParams::default()).unwrap_err();
    assert!(err.to_string().contains("vertex 3"), "{err}");
    assert!(matches!(
        decode_mesh(&[]),
        Err(CodecError::Truncated { .. })
    ));
}

#[test]
fn truncated_and_corrupt_streams_fail_cleanly() {
    let (v, f) = common::synth_mesh("blob");
    let e = encode_mesh(&v, &f, &params(11)).unwrap();
    let b = &e.bytes;
    // Every strict prefix is an error.
    for n in 0..b.len() {
        assert!(
            decode_mesh(&b[..n]).is_err(),
            "prefix {n} of {} decoded",
            b.len()
        );
    }
    // Trailing garbage is an error.
    let mut long = b.clone();
    long.push(0);
    assert!(decode_mesh(&long).is_err());
    // Bit flips: an error, or a mesh whose indices are in range and whose size is as declared.
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..2000 {
        let mut d = b.clone();
        let bit = rng.random_range(0..d.len() * 8);
        d[bit / 8] ^= 1 << (bit % 8);
        if let Ok(m) = decode_mesh(&d) {
            assert!(m.triangles.len() <= f.len() * 2);
            assert!(m
                .triangles
                .iter()
                .flatten()
                .all(|&i| (i as usize) < m.positions.len()));
        }
    }
    // Huge declared counts with a small body are refused before any allocation.
    for (at, n) in [
        (2usize, 60_000_000u32),
        (6, 60_000_000),
        (2, 1_000_000),
        (6, 1_000_000),
    ] {
        let mut d = b.clone();
        d[at..at + 4].copy_from_slice(&n.to_le_bytes());
        assert!(
            matches!(decode_mesh(&d), Err(CodecError::Limits { .. })),
            "offset {at} = {n}"
        );
    }
    // Random bytes after a valid header.
    for seed in 0..200u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut d = b[..38].to_vec();
        d[34..38].copy_from_slice(&(rng.random_range(0..400u32)).to_le_bytes());
        d.extend((0..rng.random_range(0..800)).map(|_| rng.random::<u8>()));
        let _ = decode_mesh(&d);
    }
}

/// A random triangle soup: arbitrary topology, including repeated corners.
fn soup() -> impl Strategy<Value = Mesh> {
    (1usize..30).prop_flat_map(|nv| {
        (
            prop::collection::vec(prop::array::uniform3(-10.0f32..10.0), nv),
            prop::collection::vec(prop::array::uniform3(0..nv as u32), 1..60),
        )
    })
}

/// A grid with random triangles removed and random ones flipped, plus a random soup.
fn damaged_grid() -> impl Strategy<Value = Mesh> {
    (3usize..12, prop::collection::vec(0u8..10, 242), soup()).prop_map(|(n, ops, extra)| {
        let (v, f) = common::grid_mesh(n);
        let f: Vec<[u32; 3]> = f
            .into_iter()
            .zip(ops.iter().cycle())
            .filter(|(_, &o)| o != 0)
            .map(|(t, &o)| if o == 1 { [t[0], t[2], t[1]] } else { t })
            .collect();
        let f = if f.is_empty() { vec![[0, 1, 2]] } else { f };
        join(&(v, f), &extra, 0.5)
    })
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 64,
        failure_persistence: None,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed),
        ..ProptestConfig::default()
    })]

    #[test]
    fn random_soups_round_trip(m in soup(), bits in 1u8..=16) {
        check(&m.0, &m.1, bits);
    }

    #[test]
    fn damaged_grids_round_trip(m in damaged_grid(), bits in 1u8..=16) {
        check(&m.0, &m.1, bits);
    }
}

/// Bytes of the mesh stream at 10, 11 and 12 bits on the fixture and synthetic meshes, next to
/// meshopt's index + vertex codecs with zstd (`-- --nocapture` prints the table).
#[test]
fn mesh_figures() {
    for (name, m) in common::figure_meshes() {
        let mut line = format!("{name:16} {:5} v {:5} t", m.0.len(), m.1.len());
        for bits in [10u8, 11, 12] {
            let params = params(bits);
            let e = encode_mesh(&m.0, &m.1, &params).unwrap();
            assert_eq!(decode_mesh(&e.bytes).unwrap(), e.mesh);
            let r = common::meshopt_reference_bytes(&m, bits);
            assert!(
                e.bytes.len() < r,
                "{name} at {bits} bits: {} >= meshopt {r}",
                e.bytes.len()
            );
            if name == "spot-36" && bits == 10 {
                // The previous codec (meshopt index codec + zstd) took 9,753 bytes here; the
                // target is at least 40% less.
                assert!(e.bytes.len() * 10 <= 9_753 * 6, "{} bytes", e.bytes.len());
            }
            // Connectivity length: the u32 after the 34-byte header (docs/FORMAT.md).
            let conn = u32::from_le_bytes(e.bytes[34..38].try_into().unwrap());
            line += &format!(
                " | {bits} bit: {:6} B (conn {conn:5}; {:5.2} bit/v), meshopt+zstd {:6}",
                e.bytes.len(),
                e.bytes.len() as f64 * 8.0 / m.0.len() as f64,
                r
            );
        }
        println!("{line}");
    }
}
