//! Rasterizer, atlas and sampling-matrix benchmarks on spot-36 (skipped without `../shared`).

use std::path::PathBuf;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector3;
use wavetex_geometry::{
    rasterize, Atlas, AtlasParams, Camera, Light, Mesh, RasterParams, SampleMatrix, ShadowMap,
    ShadowParams,
};

fn fixture() -> Option<(Mesh, Vec<Camera>, Light)> {
    let dir = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/fixtures/spot-36"
    ));
    let Ok(text) = std::fs::read_to_string(dir.join("capture.json")) else {
        eprintln!("skipping: ../shared not found");
        return None;
    };
    let json: serde_json::Value = serde_json::from_str(&text).ok()?;
    let mesh = Mesh::load(&dir.join(json["mesh"].as_str()?)).ok()?;
    let mut cams = Vec::new();
    let mut light = None;
    for v in json["views"].as_array()? {
        let c = &v["camera"];
        let mut m = [[0.0; 4]; 4];
        for (r, row) in c["world_to_camera"].as_array()?.iter().enumerate() {
            for (k, x) in row.as_array()?.iter().enumerate() {
                m[r][k] = x.as_f64()?;
            }
        }
        let f = |k: &str| c[k].as_f64();
        cams.push(
            Camera::new(
                f("width")? as u32,
                f("height")? as u32,
                f("fx")?,
                f("fy")?,
                f("cx")?,
                f("cy")?,
                m,
            )
            .ok()?,
        );
        if light.is_none() {
            let p = v["light"]["position"].as_array()?;
            light = Some(Light::Point {
                position: nalgebra::Point3::new(p[0].as_f64()?, p[1].as_f64()?, p[2].as_f64()?),
                intensity: [1.0; 3],
            });
        }
    }
    Some((mesh, cams, light?))
}

fn benches(c: &mut Criterion) {
    let Some((mesh, cams, light)) = fixture() else {
        return;
    };
    let cam = cams[0];
    let s = 4.0;
    let big = Camera {
        width: cam.width * 4,
        height: cam.height * 4,
        fx: cam.fx * s,
        fy: cam.fy * s,
        cx: (cam.cx + 0.5) * s - 0.5,
        cy: (cam.cy + 0.5) * s - 0.5,
        ..cam
    };
    let p4 = RasterParams {
        samples_per_axis: 4,
        ..Default::default()
    };
    let p2 = RasterParams {
        samples_per_axis: 2,
        ..Default::default()
    };
    c.bench_function("rasterize spot 128x128 4x4", |b| {
        b.iter(|| rasterize(&mesh, &cam, &p4))
    });
    c.bench_function("rasterize spot 512x512 2x2", |b| {
        b.iter(|| rasterize(&mesh, &big, &p2))
    });
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    c.bench_function("rasterize spot 512x512 2x2 (1 thread)", |b| {
        b.iter(|| one.install(|| rasterize(&mesh, &big, &p2)))
    });
    // The density these figures were first measured at (the default is now the pipeline's 1.0).
    let tpp04 = AtlasParams {
        texels_per_pixel: 0.4,
        ..AtlasParams::default()
    };
    c.bench_function("atlas build spot-36 (36 views)", |b| {
        b.iter(|| Atlas::build(&mesh, &cams, &tpp04))
    });
    let atlas = Atlas::build(&mesh, &cams, &tpp04);
    let r4 = rasterize(&mesh, &cam, &p4);
    c.bench_function("sample matrix spot 128x128 4x4", |b| {
        b.iter(|| SampleMatrix::build(&atlas, &r4))
    });
    c.bench_function("texel graph spot-36", |b| b.iter(|| atlas.texel_graph()));
    let map = ShadowMap::build(&mesh, &light, &ShadowParams::default());
    c.bench_function("shadow map build 1024", |b| {
        b.iter(|| ShadowMap::build(&mesh, &light, &ShadowParams::default()))
    });
    let pts = atlas.texel_positions();
    let nrm = atlas.texel_normals();
    c.bench_function("shadow lit queries (all texels)", |b| {
        b.iter(|| pts.iter().zip(nrm).filter(|(p, n)| map.lit(p, n)).count())
    });
    let _ = Vector3::<f64>::z();
}

criterion_group!(g, benches);
criterion_main!(g);
