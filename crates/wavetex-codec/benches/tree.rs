//! Tree coder throughput with and without sibling contexts: a residual-shaped matrix of 25,000
//! rows (RAHT coefficients, binary parent tree, 12 scale classes) by 108 columns (3 channels x
//! 36 view coefficients in 4 bands of one class each, column parent one band coarser), about 2%
//! nonzero, the nonzeros of neighbouring columns of a band sharing rows as a texel's view
//! coefficients do. Seeded, so every run codes the same matrix.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rand::{Rng, SeedableRng};
use wavetex_codec::tree::{TreeCoder, TreeShape, NO_PARENT};

fn matrix(rows: usize, cols: usize) -> (TreeCoder, Vec<i32>) {
    let rp: Vec<u32> = (0..rows)
        .map(|r| if r == 0 { NO_PARENT } else { (r / 2) as u32 })
        .collect();
    let rc: Vec<u8> = (0..rows)
        .map(|r| (usize::BITS - r.leading_zeros()).min(11) as u8)
        .collect();
    // Per channel: 36 columns, bands [0, 9) [9, 18) [18, 36)... in Mallat order of 2 levels:
    // approximation 0..9, detail 9..18, detail 18..36.
    let band = |k: usize| {
        if k < 9 {
            0
        } else if k < 18 {
            1
        } else {
            2
        }
    };
    let mut cp = vec![NO_PARENT; cols];
    let mut cc = vec![0u8; cols];
    for c in 0..cols {
        let (ch, k) = (c / 36, c % 36);
        cc[c] = (ch * 3 + band(k)) as u8;
        cp[c] = if k < 9 {
            if ch > 0 {
                k as u32
            } else {
                NO_PARENT
            }
        } else if k < 18 {
            (c - 9) as u32
        } else {
            (ch * 36 + k / 2) as u32
        };
    }
    let coder = TreeCoder::new(&TreeShape {
        row_parent: &rp,
        row_class: &rc,
        col_parent: &cp,
        col_class: &cc,
    })
    .unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(13);
    let active: Vec<f64> = (0..rows)
        .map(|_| if rng.random_bool(0.05) { 0.3 } else { 0.005 })
        .collect();
    let q = (0..rows * cols)
        .map(|i| {
            if rng.random_bool(active[i / cols]) {
                let m = if rng.random_bool(0.2) {
                    rng.random_range(2..30)
                } else {
                    1
                };
                if rng.random_bool(0.5) {
                    -m
                } else {
                    m
                }
            } else {
                0
            }
        })
        .collect();
    (coder, q)
}

fn bench(c: &mut Criterion) {
    let (rows, cols) = (25_000usize, 108usize);
    let (plain, q) = matrix(rows, cols);
    let nz = q.iter().filter(|&&v| v != 0).count();
    let mut g = c.benchmark_group("tree_25000x108");
    g.throughput(Throughput::Elements(q.len() as u64));
    g.sample_size(10);
    for on in [false, true] {
        let coder = plain.clone().with_sibling_contexts(on);
        let data = coder.encode(&q).unwrap();
        eprintln!(
            "sibling contexts {on}: {nz} nonzero ({:.2}%), {} bytes, {:.2} bits/nonzero",
            100.0 * nz as f64 / q.len() as f64,
            data.len(),
            data.len() as f64 * 8.0 / nz as f64
        );
        let name = if on { "siblings" } else { "plain" };
        g.bench_function(format!("encode_{name}"), |b| {
            b.iter(|| coder.encode(std::hint::black_box(&q)).unwrap())
        });
        g.bench_function(format!("decode_{name}"), |b| {
            b.iter(|| coder.decode(std::hint::black_box(&data)).unwrap())
        });
        g.bench_function(format!("decode_sparse_{name}"), |b| {
            b.iter(|| coder.decode_sparse(std::hint::black_box(&data)).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
