//! 3-D forward + inverse, db4 periodization, 2 levels on every axis:
//! (a) a batch of 5,856 blocks of 36 x 8 x 8 (f32), (b) one 64 x 64 x 64 block (f64).
//! Thread count: set RAYON_NUM_THREADS. Compare with scripts/bench_pywt.py.

use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use std::hint::black_box;
use wavetex_wavelet::{Plan, Scratch, Wavelet};

fn bench(c: &mut Criterion) {
    let w = Wavelet::from_name("db4").unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);

    let plan = Plan::<f32>::new(&w, &[36, 8, 8], &[2, 2, 2]).unwrap();
    let mut batch: Vec<f32> = (0..5856 * plan.block_len())
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let threads = rayon::current_num_threads();
    c.bench_function(
        &format!("batch_5856x36x8x8_f32_fwd_inv_threads{threads}"),
        |b| {
            b.iter(|| {
                plan.forward_batch(black_box(&mut batch)).unwrap();
                plan.inverse_batch(black_box(&mut batch)).unwrap();
            })
        },
    );

    let plan = Plan::<f64>::new(&w, &[64, 64, 64], &[2, 2, 2]).unwrap();
    let mut block: Vec<f64> = (0..plan.block_len())
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let mut s = Scratch::new(&plan);
    c.bench_function("block_64x64x64_f64_fwd_inv", |b| {
        b.iter(|| {
            plan.forward(black_box(&mut block), &mut s).unwrap();
            plan.inverse(black_box(&mut block), &mut s).unwrap();
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
