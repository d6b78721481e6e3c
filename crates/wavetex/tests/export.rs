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
    assert_eq!(report.normal_map, !m.params.normals.is_empty());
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
    let ext = &g.json["materials"][0]["extensions"]["KHR_materials_specular"];
    assert_eq!(g.json["extensionsUsed"][0], "KHR_materials_specular");
    assert_eq!(ext["specularColorFactor"][0], 25.0);
    let spec_tex = ext["specularColorTexture"]["index"].as_u64().unwrap() as usize;
    let spec = image(
        &g,
        g.json["textures"][spec_tex]["source"].as_u64().unwrap() as usize,
    );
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
        let sp = spec
            .get_pixel(x.min(spec.width() - 1), y.min(spec.height() - 1))
            .0;
        // F0 of the Torrance–Sparrow lobe: 8 pi sigma^2 K_s, the 0.04 of the extension's
        // dielectric undone by the factor 25.
        let s2 = f64::from(m.params.sigma[t]).powi(2);
        let want_s = m.params.ks[t].map(|k| {
            let f0 = 8.0 * std::f64::consts::PI * s2 * f64::from(k);
            wavetex::io::linear_to_srgb8(f0.clamp(0.0, 1.0) as f32)
        });
        assert_eq!(sp, want_s, "specular F0 of texel {t}");
        checked += 1;
    }
    assert!(checked > 1000, "{checked} texels checked");
}

#[test]
fn a_bad_albedo_scale_is_refused_by_name() {
    let e = glb_bytes(model(), &ExportParams { albedo_scale: -1.0 }).unwrap_err();
    assert!(e.to_string().contains("albedo_scale"), "{e}");
}

/// [`model`] with a normal map: each texel's mesh normal tilted by up to 25 degrees in a seeded
/// random direction.
fn model_with_normals() -> &'static Model {
    static M: OnceLock<Model> = OnceLock::new();
    M.get_or_init(|| {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut m = model().clone();
        m.params.normals = (0..m.atlas.texel_count)
            .map(|t| {
                let n = m.atlas.texel_normal(t).normalize();
                let a = if n.x.abs() < 0.9 {
                    nalgebra::Vector3::x()
                } else {
                    nalgebra::Vector3::y()
                };
                let (e1, e2) = (n.cross(&a).normalize(), n.cross(&n.cross(&a)).normalize());
                let (phi, tilt) = (
                    rng.random_range(0.0..std::f64::consts::TAU),
                    rng.random_range(0.0..25f64.to_radians()),
                );
                (n * tilt.cos() + (e1 * phi.cos() + e2 * phi.sin()) * tilt.sin()).normalize()
            })
            .collect();
        m
    })
}

/// The normal texture, read back through the glTF's own `NORMAL` and `TANGENT` attributes as a
/// viewer builds its tangent frame (interpolated at the texel, the tangent made orthogonal, the
/// bitangent `cross(N, T) w`), gives the model's normal of every used texel.
#[test]
fn the_normal_map_reads_back_as_the_model_normals() {
    let m = model_with_normals();
    assert_eq!(m.params.normals.len(), m.atlas.texel_count, "a normal map");
    let (bytes, report) = glb_bytes(m, &ExportParams::default()).expect("export");
    assert!(report.normal_map);
    let g = parse(&bytes);
    let prim = &g.json["meshes"][0]["primitives"][0];
    let tan_acc = prim["attributes"]["TANGENT"].as_u64().expect("TANGENT") as usize;
    assert_eq!(g.json["accessors"][tan_acc]["type"], "VEC4");
    let tex = g.json["materials"][0]["normalTexture"]["index"]
        .as_u64()
        .expect("normalTexture") as usize;
    let src = g.json["textures"][tex]["source"].as_u64().unwrap() as usize;
    let img = image(&g, src);
    let (nrm, tan, uv) = (floats(&g, 1), floats(&g, tan_acc), floats(&g, 2));
    let (w, h) = (f64::from(img.width()), f64::from(img.height()));
    let v3 = |a: &[f32]| nalgebra::Vector3::new(f64::from(a[0]), f64::from(a[1]), f64::from(a[2]));
    let mut errs = Vec::new();
    for t in 0..m.atlas.texel_count {
        if !m.atlas.is_texel_used(t) {
            continue;
        }
        let tri = m.atlas.texel_triangle(t) as usize;
        let b = m.atlas.texel_barycentric(t);
        let (mut n, mut tg) = (nalgebra::Vector3::zeros(), nalgebra::Vector3::zeros());
        let (mut u, mut v) = (0.0, 0.0);
        for (k, &bk) in b.iter().enumerate() {
            let i = tri * 3 + k;
            n += v3(&nrm[i * 3..]) * bk;
            tg += v3(&tan[i * 4..]) * bk;
            u += bk * f64::from(uv[i * 2]);
            v += bk * f64::from(uv[i * 2 + 1]);
        }
        let sign = f64::from(tan[tri * 12 + 3]);
        let n = n.normalize();
        let tg = (tg - n * n.dot(&tg)).normalize();
        let bt = n.cross(&tg) * sign;
        let (x, y) = ((u * w).floor() as u32, (v * h).floor() as u32);
        let c = img
            .get_pixel(x.min(img.width() - 1), y.min(img.height() - 1))
            .0;
        let d = c.map(|x| f64::from(x) / 255.0 * 2.0 - 1.0);
        let got = (tg * d[0] + bt * d[1] + n * d[2]).normalize();
        let want = m.params.normals[t].normalize();
        errs.push(got.dot(&want).clamp(-1.0, 1.0).acos().to_degrees());
    }
    errs.sort_by(f64::total_cmp);
    let (median, p99) = (errs[errs.len() / 2], errs[errs.len() * 99 / 100]);
    eprintln!(
        "{} texels: normal error median {median:.3} deg, p99 {p99:.3}, max {:.3}",
        errs.len(),
        errs[errs.len() - 1]
    );
    assert!(errs.len() > 1000);
    // 8-bit components: about 0.3 degrees at most.
    assert!(median < 0.3 && p99 < 0.5, "median {median}, p99 {p99}");
}

/// The Khronos glTF-Validator (`npm install gltf-validator`, found by `node` from the working
/// folder or `NODE_PATH`) reports no error and no warning on an exported model with a normal
/// map; skipped, saying so, where `node` or the validator is missing.
#[test]
fn the_khronos_validator_finds_no_error_or_warning() {
    let node_ok = std::process::Command::new("node")
        .args(["-e", "require('gltf-validator')"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !node_ok {
        eprintln!(
            "skipping: node with the gltf-validator package not found \
             (npm install gltf-validator; NODE_PATH=.../node_modules)"
        );
        return;
    }
    let tmp = tempfile::tempdir().expect("tempdir");
    for (name, m) in [("plain", model()), ("normals", model_with_normals())] {
        let (bytes, _) = glb_bytes(m, &ExportParams::default()).expect("export");
        let path = tmp.path().join(format!("{name}.glb"));
        std::fs::write(&path, &bytes).expect("write");
        let script = "const v = require('gltf-validator'); \
            const b = new Uint8Array(require('fs').readFileSync(process.argv[1])); \
            v.validateBytes(b).then(r => console.log(JSON.stringify({e: r.issues.numErrors, \
            w: r.issues.numWarnings, m: r.issues.messages.map(x => x.code + ' ' + x.pointer)}))) \
            .catch(e => { console.error(e); process.exit(2); });";
        let out = std::process::Command::new("node")
            .args(["-e", script])
            .arg(&path)
            .output()
            .expect("node");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let r: serde_json::Value = serde_json::from_slice(&out.stdout).expect("report");
        eprintln!("glTF-Validator on the {name} model: {r}");
        assert_eq!(r["e"], 0, "{name}: {r}");
        assert_eq!(r["w"], 0, "{name}: {r}");
    }
}

/// `--maps`: the parameter maps as float EXR in the `.glb`'s texture layout, each texel's value
/// exactly at its place (read through its triangle's texture coordinates, as the base colour
/// above); `normal.exr` only with a normal map.
#[test]
fn the_exr_maps_hold_the_parameters_in_the_texture_layout() {
    for (m, with_normals) in [(model(), false), (model_with_normals(), true)] {
        let tmp = tempfile::tempdir().expect("tempdir");
        let dir = tmp.path().join("maps");
        let files = wavetex::export::write_maps(m, &dir).expect("maps");
        assert_eq!(files.len(), 3 + usize::from(with_normals));
        let (bytes, _) = glb_bytes(m, &ExportParams::default()).expect("export");
        let g = parse(&bytes);
        let uv = floats(&g, 2);
        let read = |name: &str| {
            image::open(dir.join(name))
                .unwrap_or_else(|e| panic!("{name}: {e}"))
                .to_rgba32f()
        };
        let (kd, ks, sigma) = (read("kd.exr"), read("ks.exr"), read("sigma.exr"));
        let normal = with_normals.then(|| read("normal.exr"));
        assert_eq!(dir.join("normal.exr").exists(), with_normals);
        let (w, h) = (f64::from(kd.width()), f64::from(kd.height()));
        let mut checked = 0;
        for t in (0..m.atlas.texel_count).filter(|&t| m.atlas.is_texel_used(t)) {
            let tri = m.atlas.texel_triangle(t) as usize;
            let b = m.atlas.texel_barycentric(t);
            let (mut u, mut v) = (0.0f64, 0.0f64);
            for (k, &bk) in b.iter().enumerate() {
                u += bk * f64::from(uv[tri * 6 + k * 2]);
                v += bk * f64::from(uv[tri * 6 + k * 2 + 1]);
            }
            let (x, y) = ((u * w).floor() as u32, (v * h).floor() as u32);
            let at = |img: &image::Rgba32FImage| img.get_pixel(x, y).0;
            assert_eq!(at(&kd)[..3], m.params.kd[t], "K_d of texel {t}");
            assert_eq!(at(&ks)[..3], m.params.ks[t], "K_s of texel {t}");
            assert_eq!(
                at(&sigma)[..3],
                [m.params.sigma[t]; 3],
                "sigma of texel {t}"
            );
            assert_eq!(at(&kd)[3], 1.0);
            if let Some(n) = &normal {
                let want = m.params.normals[t].normalize();
                let got = at(n);
                for c in 0..3 {
                    assert!(
                        (f64::from(got[c]) - want[c]).abs() < 1e-6,
                        "normal of texel {t}"
                    );
                }
            }
            checked += 1;
        }
        assert!(checked > 1000, "{checked} texels checked");
    }
}

/// A viewer's texture lookup anywhere inside a triangle (the four taps of bilinear filtering at
/// points on a barycentric grid, its edges included) reads only base colours of that triangle's
/// own texels (or, in a joined pair, its partner's, across the shared edge): never the other
/// triangle of a patch whose two triangles are not mesh neighbours (those are split into a
/// square each; before, their diagonal showed as coloured lines).
#[test]
fn lookups_inside_a_triangle_read_only_its_own_texels() {
    let m = model();
    let (bytes, report) = glb_bytes(m, &ExportParams::default()).expect("export");
    assert!(report.split_pairs > 0, "the test model has unjoined pairs");
    let g = parse(&bytes);
    let uv = floats(&g, 2);
    let base = image(&g, 0);
    let colour = |t: usize| {
        m.params.kd[t].map(|k| {
            wavetex::io::linear_to_srgb8(
                (f64::from(k) * std::f64::consts::PI).clamp(0.0, 1.0) as f32
            )
        })
    };
    let nt = m.mesh.triangles.len();
    let mut own: Vec<std::collections::HashSet<[u8; 3]>> = vec![Default::default(); nt];
    for t in (0..m.atlas.texel_count).filter(|&t| m.atlas.is_texel_used(t)) {
        own[m.atlas.texel_triangle(t) as usize].insert(colour(t));
    }
    // A joined pair shares its diagonal (the mesh edge): each may read the other's texels there.
    let mut allowed = own.clone();
    for p in &m.atlas.patches {
        let [a, b] = p.tris.map(|t| t as usize);
        if b < nt && m.atlas.triangle_slot(a).joined {
            let (ca, cb) = (own[a].clone(), own[b].clone());
            allowed[a].extend(cb);
            allowed[b].extend(ca);
        }
    }
    let (w, h) = (f64::from(base.width()), f64::from(base.height()));
    const N: usize = 12;
    let (mut taps, mut foreign) = (0usize, 0usize);
    for (tri, colours) in allowed.iter().enumerate() {
        if own[tri].is_empty() {
            continue;
        }
        for a in 0..=N {
            for b in 0..=N - a {
                let bc = [
                    a as f64 / N as f64,
                    b as f64 / N as f64,
                    (N - a - b) as f64 / N as f64,
                ];
                let (mut u, mut v) = (0.0, 0.0);
                for k in 0..3 {
                    u += bc[k] * f64::from(uv[tri * 6 + k * 2]);
                    v += bc[k] * f64::from(uv[tri * 6 + k * 2 + 1]);
                }
                // Bilinear taps: the texel centres around the point.
                let (x, y) = (u * w - 0.5, v * h - 0.5);
                for (px, py) in [
                    (x.floor(), y.floor()),
                    (x.floor() + 1.0, y.floor()),
                    (x.floor(), y.floor() + 1.0),
                    (x.floor() + 1.0, y.floor() + 1.0),
                ] {
                    let (px, py) = (px.clamp(0.0, w - 1.0) as u32, py.clamp(0.0, h - 1.0) as u32);
                    taps += 1;
                    if !colours.contains(&base.get_pixel(px, py).0) {
                        foreign += 1;
                    }
                }
            }
        }
    }
    eprintln!("{taps} taps, {foreign} read another triangle's colour");
    assert_eq!(
        foreign, 0,
        "{foreign} of {taps} taps read another triangle's colour"
    );
}
