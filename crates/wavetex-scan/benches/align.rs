//! Alignment speed: 12 synthetic turntable scans at the fixture's sensor size (200 x 200), and
//! the shared `spot-scans` fixture when `../shared` is present. Whole `align` (normals, trees,
//! overlap, joint solve): `cargo bench -p wavetex-scan --bench align`.

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use wavetex_scan::synth::{turntable_scans, SynthParams};
use wavetex_scan::{align, AlignParams, ScansFile};

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("align");
    group.sample_size(10);
    let (scans, _, _) = turntable_scans(&SynthParams {
        resolution: 200,
        ..SynthParams::default()
    });
    group.bench_function("synthetic_12_scans_200px", |b| {
        b.iter(|| align(&scans, &AlignParams::default()).expect("aligns"))
    });
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures/spot-scans");
    if let Ok(file) = ScansFile::load(&dir.join("scans.json")) {
        let scans = file.load_scans(&dir).expect("reads the fixture");
        group.bench_function("spot_scans_12", |b| {
            b.iter(|| align(&scans, &AlignParams::default()).expect("aligns"))
        });
    } else {
        eprintln!("spot_scans_12 skipped: {} not found", dir.display());
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
