//! Reading + unwrapping + separating `../shared/fixtures/spot-36` (skipped when absent):
//! `cargo bench -p wavetex-capture --bench unwrap -- --warm-up-time 1 --measurement-time 3`.

use std::path::PathBuf;

use criterion::{criterion_group, criterion_main, Criterion};
use wavetex_capture::{unwrap, Capture, UnwrapParams};

fn bench(c: &mut Criterion) {
    let dir = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/fixtures/spot-36"
    ));
    if !dir.is_dir() {
        eprintln!("skipping: ../shared not found");
        return;
    }
    let mut g = c.benchmark_group("spot-36");
    g.sample_size(10);
    g.bench_function("open", |b| b.iter(|| Capture::open(&dir).unwrap()));
    let cap = Capture::open(&dir).unwrap();
    g.bench_function("unwrap+separate", |b| {
        b.iter(|| unwrap(&cap, &UnwrapParams::default()).expect("unwrap"))
    });
    g.bench_function("open+unwrap+separate", |b| {
        b.iter(|| {
            let cap = Capture::open(&dir).unwrap();
            unwrap(&cap, &UnwrapParams::default()).expect("unwrap")
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
