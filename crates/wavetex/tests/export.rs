//! glTF export: a valid GLB container whose JSON, buffers and textures agree with the model: every
//! texel's base colour at its place in the texture, every triangle's texture coordinates inside
//! its own patch (so a viewer samples the right texels).

use std::sync::OnceLock;

use wavetex::export::{glb_bytes, ExportParams};
use wavetex::synth::{synthesize, SynthParams};
use wavetex::{build, BuildParams, Model, NoProgress};
use wavetex_capture::Capture;

fn model() -> &'static Model {
    static M: OnceLock<Model> = OnceLock::new();
    M.get_or_init(|| {
        let tmp = tempfile::tempdir().expect("tempdir");
        let mut p = SynthParams::default();
        p.rig.size = 48;
        p.views = 8;
        p.rings = 8;
        synthesize(tmp.path(), &p).expect("synthesize");
        let cap = Capture::open(tmp.path()).expect("open");
        build(&cap, &BuildParams::default(), &NoProgress)
            .expect("build")
            .model
    })
}

struct Glb {
    json: serde_json::Value,
    bin: Vec<u8>,
}

fn parse(bytes: &[u8]) -> Glb {
    assert_eq!(&bytes[0..4], b"glTF");
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap()) as usize;
    assert_eq!(u32_at(4), 2, "container version");
    assert_eq!(u32_at(8), bytes.len(), "declared length");
    let jl = u32_at(12);
    assert_eq!(&bytes[16..20], b"JSON");
    assert!(jl.is_multiple_of(4));
    let json: serde_json::Value = serde_json::from_slice(&bytes[20..20 + jl]).expect("JSON chunk");
    let bo = 20 + jl;
    let bl = u32_at(bo);
    assert_eq!(&bytes[bo + 4..bo + 8], b"BIN\0");
    assert_eq!(bo + 8 + bl, bytes.len());
    Glb {
        json,
        bin: bytes[bo + 8..].to_vec(),
    }
}

fn view(g: &Glb, index: usize) -> &[u8] {
    let v = &g.json["bufferViews"][index];
    let o = v["byteOffset"].as_u64().unwrap() as usize;
    let n = v["byteLength"].as_u64().unwrap() as usize;
    &g.bin[o..o + n]
}

fn floats(g: &Glb, accessor: usize) -> Vec<f32> {
    let a = &g.json["accessors"][accessor];
    let bytes = view(g, a["bufferView"].as_u64().unwrap() as usize);
    bytes
        .chunks(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

fn image(g: &Glb, index: usize) -> image::RgbImage {
    let v = g.json["images"][index]["bufferView"].as_u64().unwrap() as usize;
    image::load_from_memory(view(g, v)).expect("PNG").to_rgb8()
}

#[test]
fn the_glb_is_consistent_with_the_model() {
    let m = model();
    let (bytes, report) = glb_bytes(m, &ExportParams::default()).expect("export");
    assert_eq!(report.bytes, bytes.len());
    let g = parse(&bytes);
    assert_eq!(g.json["asset"]["version"], "2.0");
    let nt = m.mesh.triangles.len();
    assert_eq!(report.triangles, nt);
    let pos = floats(&g, 0);
    let uv = floats(&g, 2);
    assert_eq!(pos.len(), nt * 9);
    assert_eq!(uv.len(), nt * 6);
    assert_eq!(g.json["accessors"][0]["count"], nt * 3);
    // Positions are the mesh's.
    for (t, tri) in m.mesh.triangles.iter().enumerate() {
        for (k, &v) in tri.iter().enumerate() {
            for c in 0..3 {
                let a = pos[t * 9 + k * 3 + c];
                assert!((f64::from(a) - m.mesh.positions[v as usize][c]).abs() < 1e-6);
            }
        }
    }
    let base = image(&g, 0);
    let rough = image(&g, 1);
    let (w, h) = (f64::from(base.width()), f64::from(base.height()));
    assert_eq!(
        (base.width(), base.height()),
        (report.texture_width, report.texture_height)
    );
    // Every used texel, read at its centre through its triangle's texture coordinates.
    let mut checked = 0usize;
    for t in 0..m.atlas.texel_count {
        let tri = m.atlas.texel_triangle(t);
        if tri == u32::MAX || !m.atlas.is_texel_used(t) {
            continue;
        }
        let b = m.atlas.texel_barycentric(t);
        let tri = tri as usize;
        let (mut u, mut v) = (0.0f64, 0.0f64);
        for k in 0..3 {
            u += b[k] * f64::from(uv[tri * 6 + k * 2]);
            v += b[k] * f64::from(uv[tri * 6 + k * 2 + 1]);
        }
        assert!((0.0..=1.0).contains(&u) && (0.0..=1.0).contains(&v));
        let (x, y) = ((u * w).floor() as u32, (v * h).floor() as u32);
        let px = base
            .get_pixel(x.min(base.width() - 1), y.min(base.height() - 1))
            .0;
        let want = m.params.kd[t].map(|k| {
            wavetex::io::linear_to_srgb8(
                (f64::from(k) * std::f64::consts::PI).clamp(0.0, 1.0) as f32
            )
        });
        assert_eq!(px, want, "texel {t} at ({x}, {y})");
        let r = rough
            .get_pixel(x.min(rough.width() - 1), y.min(rough.height() - 1))
            .0;
        let want_r = ((std::f64::consts::SQRT_2 * f64::from(m.params.sigma[t]))
            .sqrt()
            .clamp(0.0, 1.0)
            * 255.0)
            .round() as u8;
        assert_eq!(r, [0, want_r, 0], "roughness of texel {t}");
        checked += 1;
    }
    assert!(checked > 1000, "{checked} texels checked");
}

#[test]
fn a_bad_albedo_scale_is_refused_by_name() {
    let e = glb_bytes(model(), &ExportParams { albedo_scale: -1.0 }).unwrap_err();
    assert!(e.to_string().contains("albedo_scale"), "{e}");
}
