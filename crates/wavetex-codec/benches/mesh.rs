//! Mesh codec speed: encode and decode of the spot-36 mesh (2,930 vertices, 5,856 triangles;
//! `../shared`, else the synthetic blob) at 12 bits, the pipeline's default grid.

#[path = "../tests/common/mod.rs"]
mod common;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use wavetex_codec::mesh::{decode_mesh, encode_mesh, MeshParams};

fn bench(c: &mut Criterion) {
    let (name, (v, f)) = match common::fixture_mesh("spot-36") {
        Some(m) => ("spot36", m),
        None => ("synth_blob", common::synth_mesh("blob")),
    };
    let params = MeshParams { position_bits: 12 };
    let data = encode_mesh(&v, &f, &params).unwrap().bytes;
    eprintln!(
        "{name}: {} vertices, {} triangles, {} bytes at 12 bits",
        v.len(),
        f.len(),
        data.len()
    );
    let mut g = c.benchmark_group(format!("mesh_{name}_12bit"));
    g.throughput(Throughput::Elements(f.len() as u64));
    g.sample_size(20);
    g.bench_function("encode", |b| {
        b.iter(|| encode_mesh(std::hint::black_box(&v), &f, &params).unwrap())
    });
    g.bench_function("decode", |b| {
        b.iter(|| decode_mesh(std::hint::black_box(&data)).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
