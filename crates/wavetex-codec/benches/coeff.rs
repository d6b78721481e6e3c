//! Coefficient coder throughput: 5,856 blocks of 36 x 8 x 8 (spot's patch count) at 2% nonzero
//! (Laplacian coefficients, scale 0.8^band, quantised at the 98% quantile: `tests/common`).

#[path = "../tests/common/mod.rs"]
mod common;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use wavetex_codec::coeff::CoeffCoder;
use wavetex_wavelet::{Plan, Wavelet};

fn bench(c: &mut Criterion) {
    let shape = [36usize, 8, 8];
    let w = Wavelet::from_name("db4").unwrap();
    let bands = Plan::<f32>::new(&w, &shape, &[2, 3, 3])
        .unwrap()
        .band_map()
        .unwrap();
    let coder = CoeffCoder::new(&shape, &bands).unwrap();
    let n = 5856;
    let q = common::sparse_blocks(42, n, &bands, 0.02);
    let nz = q.iter().filter(|&&v| v != 0).count();
    let data = coder.encode(&q).unwrap();
    eprintln!(
        "{n} blocks, {nz} nonzero ({:.2}%), {} bytes, {:.2} bits/nonzero",
        100.0 * nz as f64 / q.len() as f64,
        data.len(),
        data.len() as f64 * 8.0 / nz as f64
    );
    let mut g = c.benchmark_group("coeff_5856x36x8x8_2pct");
    g.throughput(Throughput::Elements(q.len() as u64));
    g.sample_size(10);
    g.bench_function("encode", |b| {
        b.iter(|| coder.encode(std::hint::black_box(&q)).unwrap())
    });
    g.bench_function("decode", |b| {
        b.iter(|| coder.decode(std::hint::black_box(&data), n).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
