//! Shared helpers for the integration tests: synthetic wavelet-like coefficient blocks.
#![allow(dead_code)]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wavetex_wavelet::{Plan, Wavelet};

/// Band map of a 3-D residual block transform (views x s x s).
pub fn band_map_3d(shape: &[usize], levels: &[usize]) -> Vec<u8> {
    let w = Wavelet::from_name("db4").unwrap();
    Plan::<f32>::new(&w, shape, levels)
        .unwrap()
        .band_map()
        .unwrap()
}

/// Laplacian samples whose scale halves per band id (coarse bands large), then quantised with the
/// step that keeps about `keep` of them nonzero (step = the (1-keep) quantile of |c|).
pub fn sparse_blocks(seed: u64, n_blocks: usize, band_map: &[u8], keep: f64) -> Vec<i32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let bl = band_map.len();
    let mut c = Vec::with_capacity(n_blocks * bl);
    for _ in 0..n_blocks {
        for &b in band_map {
            let scale = 0.8f64.powi(b as i32);
            let u: f64 = rng.random_range(-0.5..0.5f64);
            let lap = -scale * u.signum() * (1.0 - 2.0 * u.abs()).max(1e-300).ln();
            c.push(lap);
        }
    }
    let mut mags: Vec<f64> = c.iter().map(|v| v.abs()).collect();
    let k = ((1.0 - keep) * mags.len() as f64) as usize;
    let k = k.min(mags.len() - 1);
    mags.select_nth_unstable_by(k, |a, b| a.total_cmp(b));
    let thr = mags[k];
    c.iter()
        .map(|&v| {
            if v.abs() < thr {
                0
            } else {
                (v / thr).round() as i32
            }
        })
        .collect()
}

/// A mesh as positions and triangles.
pub type Mesh = (Vec<[f32; 3]>, Vec<[u32; 3]>);

/// `../shared` relative to the workspace, if present.
pub fn shared_dir() -> Option<std::path::PathBuf> {
    let p = std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared"));
    if p.is_dir() {
        Some(p)
    } else {
        println!("skipping: ../shared not found");
        None
    }
}

/// Parses the `v` and `f` lines of an OBJ file (1-based indices, `a/b/c` forms allowed).
pub fn parse_obj(text: &str) -> Mesh {
    let mut v = Vec::new();
    let mut f = Vec::new();
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f32> = it.take(3).map(|s| s.parse().unwrap()).collect();
                v.push([c[0], c[1], c[2]]);
            }
            Some("f") => {
                let c: Vec<u32> = it
                    .take(3)
                    .map(|s| s.split('/').next().unwrap().parse::<u32>().unwrap() - 1)
                    .collect();
                f.push([c[0], c[1], c[2]]);
            }
            _ => {}
        }
    }
    (v, f)
}

/// The spot-36 mesh, if the shared fixtures are present.
pub fn spot_mesh() -> Option<Mesh> {
    let p = shared_dir()?.join("fixtures/spot-36/mesh.obj");
    Some(parse_obj(&std::fs::read_to_string(p).unwrap()))
}

/// A small synthetic grid mesh (used when the fixtures are absent).
pub fn grid_mesh(n: usize) -> Mesh {
    let mut v = Vec::new();
    let mut f = Vec::new();
    for i in 0..n {
        for j in 0..n {
            v.push([
                i as f32 / n as f32,
                j as f32 / n as f32,
                ((i * j) as f32 * 0.1).sin() * 0.1,
            ]);
        }
    }
    for i in 0..n - 1 {
        for j in 0..n - 1 {
            let a = (i * n + j) as u32;
            f.push([a, a + 1, a + n as u32]);
            f.push([a + 1, a + n as u32 + 1, a + n as u32]);
        }
    }
    (v, f)
}

/// Residual-like blocks: per block a views x s x s sequence of a few Gaussian blobs that drift
/// with the view index plus noise, transformed with db4 (`levels`), the largest `keep` fraction
/// kept (pooled over all blocks) and quantised with step = the selection threshold.
pub fn dwt_blocks(
    seed: u64,
    n_blocks: usize,
    shape: &[usize],
    levels: &[usize],
    keep: f64,
) -> Vec<i32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (nv, s) = (shape[0], shape[1]);
    let bl = nv * s * s;
    let mut c = vec![0f32; n_blocks * bl];
    for blk in c.chunks_exact_mut(bl) {
        let blobs: Vec<[f32; 5]> = (0..3)
            .map(|_| {
                [
                    rng.random_range(0.0..s as f32),
                    rng.random_range(0.0..s as f32),
                    rng.random_range(-0.2..0.2f32),
                    rng.random_range(1.0..3.0f32),
                    rng.random_range(-20.0..20.0f32),
                ]
            })
            .collect();
        for v in 0..nv {
            for y in 0..s {
                for x in 0..s {
                    let mut val = rng.random_range(-1.0..1.0f32);
                    for b in &blobs {
                        let cx = b[0] + b[2] * v as f32;
                        let d2 = (x as f32 - cx).powi(2) + (y as f32 - b[1]).powi(2);
                        val += b[4] * (-d2 / (2.0 * b[3] * b[3])).exp();
                    }
                    blk[(v * s + y) * s + x] = val;
                }
            }
        }
    }
    let w = Wavelet::from_name("db4").unwrap();
    Plan::<f32>::new(&w, shape, levels)
        .unwrap()
        .forward_batch(&mut c)
        .unwrap();
    let mut mags: Vec<f32> = c.iter().map(|v| v.abs()).collect();
    let k = (((1.0 - keep) * mags.len() as f64) as usize).min(mags.len() - 1);
    mags.select_nth_unstable_by(k, |a, b| a.total_cmp(b));
    let thr = mags[k];
    c.iter()
        .map(|&v| {
            if v.abs() < thr {
                0
            } else {
                (v / thr).round() as i32
            }
        })
        .collect()
}

/// A mesh from `../shared/fixtures/NAME/mesh.obj`, if the shared fixtures are present.
pub fn fixture_mesh(name: &str) -> Option<Mesh> {
    let p = shared_dir()?.join("fixtures").join(name).join("mesh.obj");
    Some(parse_obj(&std::fs::read_to_string(p).ok()?))
}

/// `wavetex synth`'s procedural shapes with its default tessellation (16 rings, 32 segments),
/// written out here with the same formulas as `crates/wavetex/src/synth/shapes.rs` (this crate
/// cannot depend on the facade): `"sphere"`, `"blob"` or `"torus"`.
pub fn synth_mesh(shape: &str) -> Mesh {
    use std::f64::consts::PI;
    let (rings, segments) = (16u32, 32u32);
    let mut pos: Vec<[f64; 3]> = Vec::new();
    let mut tris = Vec::new();
    if shape == "torus" {
        let (major, minor) = (0.35, 0.15);
        for i in 0..segments {
            let u = 2.0 * PI * f64::from(i) / f64::from(segments);
            for j in 0..rings {
                let v = 2.0 * PI * f64::from(j) / f64::from(rings);
                let r = major + minor * v.cos();
                pos.push([minor * v.sin(), r * u.cos(), r * u.sin()]);
            }
        }
        let idx = |i: u32, j: u32| (i % segments) * rings + (j % rings);
        for i in 0..segments {
            for j in 0..rings {
                let (a, b) = (idx(i, j), idx(i + 1, j));
                let (c, d) = (idx(i, j + 1), idx(i + 1, j + 1));
                tris.push([a, b, d]);
                tris.push([a, d, c]);
            }
        }
    } else {
        let blob = shape == "blob";
        let radius = |theta: f64, phi: f64| {
            if blob {
                0.5 + 0.04 * (3.0 * phi).sin() * (2.0 * theta).sin()
                    + 0.02 * (5.0 * phi + 1.0).cos() * (3.0 * theta).sin()
            } else {
                0.5
            }
        };
        pos.push([0.0, radius(0.0, 0.0), 0.0]);
        for r in 1..rings {
            let theta = PI * f64::from(r) / f64::from(rings);
            for s in 0..segments {
                let phi = 2.0 * PI * f64::from(s) / f64::from(segments);
                let rad = radius(theta, phi);
                pos.push([
                    rad * theta.sin() * phi.cos(),
                    rad * theta.cos(),
                    -rad * theta.sin() * phi.sin(),
                ]);
            }
        }
        let south = pos.len() as u32;
        pos.push([0.0, -radius(PI, 0.0), 0.0]);
        let ring = |r: u32, s: u32| 1 + (r - 1) * segments + (s % segments);
        for s in 0..segments {
            tris.push([0, ring(1, s), ring(1, s + 1)]);
        }
        for r in 1..rings - 1 {
            for s in 0..segments {
                let (a, b) = (ring(r, s), ring(r, s + 1));
                let (c, d) = (ring(r + 1, s), ring(r + 1, s + 1));
                tris.push([a, c, d]);
                tris.push([a, d, b]);
            }
        }
        for s in 0..segments {
            tris.push([south, ring(rings - 1, s + 1), ring(rings - 1, s)]);
        }
    }
    (pos.iter().map(|p| p.map(|x| x as f32)).collect(), tris)
}

/// The meshes the mesh-codec figures are measured on: the shared fixtures present, then the
/// synthetic shapes.
pub fn figure_meshes() -> Vec<(String, Mesh)> {
    let mut out = Vec::new();
    for name in ["spot-36", "spot-36-coarse", "spot-12-small"] {
        if let Some(m) = fixture_mesh(name) {
            out.push((name.to_string(), m));
        }
    }
    for s in ["sphere", "torus", "blob"] {
        out.push((format!("synth {s}"), synth_mesh(s)));
    }
    out
}

/// Reference: meshopt's index and vertex codecs (vertex-cache + fetch order, positions quantised
/// to `bits` in the bounding box as `[u16; 4]`), each zstd-compressed; total bytes.
pub fn meshopt_reference_bytes(m: &Mesh, bits: u8) -> usize {
    let (v, f) = m;
    let flat: Vec<u32> = f.iter().flatten().copied().collect();
    let opt = meshopt::optimize_vertex_cache(&flat, v.len());
    let remap = meshopt::optimize_vertex_fetch_remap(&opt, v.len());
    let idx: Vec<u32> = opt.iter().map(|&i| remap[i as usize]).collect();
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in v {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let levels = ((1u32 << bits) - 1) as f32;
    let mut q = vec![[0u16; 4]; v.len()];
    for (i, p) in v.iter().enumerate() {
        let mut o = [0u16; 4];
        for a in 0..3 {
            let ext = hi[a] - lo[a];
            if ext > 0.0 {
                o[a] = ((p[a] - lo[a]) / ext * levels).round() as u16;
            }
        }
        q[remap[i] as usize] = o;
    }
    let n_used = idx.iter().map(|&i| i as usize + 1).max().unwrap_or(0);
    let ib = meshopt::encode_index_buffer(&idx, n_used).unwrap();
    let vb = meshopt::encode_vertex_buffer(&q[..n_used]).unwrap();
    zstd::bulk::compress(&ib, 19).unwrap().len() + zstd::bulk::compress(&vb, 19).unwrap().len()
}
