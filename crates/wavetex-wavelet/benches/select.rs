//! Coefficient selection at the residual coder's sizes: keep 1% of 4 M heavy-tailed `f32`
//! coefficients (radix select) and of 60,000 (quickselect, below `RADIX_SELECT_MIN_LEN`); the
//! owned RAHT forward against the borrowed one on the same 4 M values as 36 columns.
//! `cargo bench -p wavetex-wavelet --bench select`

use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use wavetex_wavelet::{keep_count, select_largest, Raht, RahtParams};

/// Laplacian-like magnitudes with a few exact zeros and ties, as quantized-scale residual
/// coefficients are.
fn coefficients(n: usize, seed: u64) -> Vec<f32> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let u: f64 = rng.random_range(1e-12..1.0);
            let s = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            if rng.random_bool(0.05) {
                0.0
            } else {
                (s * -u.ln() * 0.01) as f32
            }
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    for n in [60_000usize, 4_000_000] {
        let v = coefficients(n, 3);
        let k = keep_count(0.01, n);
        c.bench_function(&format!("select_largest_{n}_keep1"), |b| {
            b.iter(|| select_largest(&v, k))
        });
    }
    let (points, cols) = (4_000_000 / 36, 36);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let pos: Vec<[f64; 3]> = (0..points)
        .map(|_| [rng.random(), rng.random(), rng.random()])
        .collect();
    let w: Vec<f32> = (0..points).map(|_| rng.random_range(0.5f32..4.0)).collect();
    let raht = Raht::new(&pos, &w, &RahtParams { bits: 12 }).expect("tree");
    let x = coefficients(points * cols, 7);
    c.bench_function("raht_111k_x36_forward", |b| {
        b.iter(|| raht.forward(&x, cols).expect("forward"))
    });
    c.bench_function("raht_111k_x36_forward_owned", |b| {
        b.iter_batched(
            || x.clone(),
            |x| raht.forward_owned(x, cols).expect("forward"),
            criterion::BatchSize::LargeInput,
        )
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
