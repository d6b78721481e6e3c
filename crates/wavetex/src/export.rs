//! glTF 2.0 export (`wavetex export MODEL.wtex -o model.glb`): the decoded mesh with a UV layout
//! and the reflectance parameter maps as textures, for Blender, three.js, Voyager and the like.
//!
//! Layout: every atlas patch (an `s x s` square of texels, [`wavetex_geometry::Atlas`]) is
//! copied into one texture image with a one-texel gutter that repeats its border texels (so
//! bilinear filtering at a patch edge does not read a neighbour), packed in shelves by size.
//! Each triangle gets its own three vertices (a triangle's corners sit in its patch), with the
//! mesh's vertex normals and the patch-corner texture coordinates of its slot.
//!
//! Material (`pbrMetallicRoughness`, metallic 0):
//! - `baseColorTexture` (sRGB PNG) = `clamp(albedo_scale * K_d, 0, 1)`: wavetex's diffuse model is
//!   radiance `K_d E cos(theta)`, so `K_d = albedo / pi` when the images and the light intensity
//!   are in one radiometric unit ([`ExportParams::albedo_scale`] = pi by default);
//! - `metallicRoughnessTexture` (linear PNG, roughness in G) = `sqrt(sqrt(2) sigma)`: the
//!   Torrance–Sparrow facet-slope spread `sigma` matches a Beckmann roughness `m = sqrt(2) sigma`,
//!   taken as GGX `alpha = m`, and glTF's roughness is `sqrt(alpha)` (a `--specular ggx` model
//!   stores `alpha` itself).
//!
//! Not exported: `K_s` (glTF's specular model is a Fresnel term, not a free lobe scale), the
//! view-dependent residual, and a normal map (the model has none yet). The per-texel values are
//! those the renderer uses; a viewer's own shading differs from wavetex's renderer.

use std::path::Path;

use serde_json::json;
use wavetex_geometry::atlas::bary_to_uv;

use crate::model::Model;
use crate::Error;

/// Options of [`export_glb`].
#[derive(Debug, Clone, PartialEq)]
pub struct ExportParams {
    /// Factor from `K_d` to the base colour (default pi, see the module doc).
    pub albedo_scale: f64,
}

impl Default for ExportParams {
    fn default() -> Self {
        ExportParams {
            albedo_scale: std::f64::consts::PI,
        }
    }
}

/// Figures of one export.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportReport {
    /// Texture size (pixels).
    pub texture_width: u32,
    /// Texture height (pixels).
    pub texture_height: u32,
    /// Triangles written.
    pub triangles: usize,
    /// Fraction of used texels whose base colour was clipped at 1 in some channel.
    pub clipped_fraction: f64,
    /// Bytes of the `.glb`.
    pub bytes: usize,
}

/// Where each patch lands in the texture: `(x, y)` of its first texel (inside the gutter).
struct Packing {
    origin: Vec<(u32, u32)>,
    width: u32,
    height: u32,
}

/// Shelf packing of the patches (largest first), each with a one-texel gutter.
fn pack(model: &Model) -> Packing {
    let patches = &model.atlas.patches;
    let area: u64 = patches
        .iter()
        .map(|p| u64::from(p.size + 2) * u64::from(p.size + 2))
        .sum();
    let max_cell = patches.iter().map(|p| p.size + 2).max().unwrap_or(3);
    let width = ((area as f64 * 1.1).sqrt().ceil() as u32)
        .max(max_cell)
        .next_power_of_two()
        .max(64);
    let mut order: Vec<usize> = (0..patches.len()).collect();
    order.sort_by_key(|&i| (std::cmp::Reverse(patches[i].size), i));
    let mut origin = vec![(0u32, 0u32); patches.len()];
    let (mut x, mut y, mut shelf) = (0u32, 0u32, 0u32);
    for i in order {
        let cell = patches[i].size + 2;
        if x + cell > width {
            x = 0;
            y += shelf;
            shelf = 0;
        }
        origin[i] = (x + 1, y + 1);
        x += cell;
        shelf = shelf.max(cell);
    }
    Packing {
        origin,
        width,
        height: (y + shelf).max(1),
    }
}

/// Fills an RGB8 texture with one value per texel (`value(texel) -> [u8; 3]`), gutters repeating
/// the patch border.
fn texture(model: &Model, pk: &Packing, value: &dyn Fn(usize) -> [u8; 3]) -> image::RgbImage {
    let mut img = image::RgbImage::new(pk.width, pk.height);
    for (p, patch) in model.atlas.patches.iter().enumerate() {
        let s = patch.size as i64;
        let (ox, oy) = pk.origin[p];
        for j in -1..=s {
            for i in -1..=s {
                let (ci, cj) = (i.clamp(0, s - 1), j.clamp(0, s - 1));
                let t = patch.first_texel + (cj * s + ci) as usize;
                let (x, y) = (i64::from(ox) + i, i64::from(oy) + j);
                img.put_pixel(x as u32, y as u32, image::Rgb(value(t)));
            }
        }
    }
    img
}

fn png_bytes(img: &image::RgbImage) -> Result<Vec<u8>, Error> {
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .map_err(|e| Error::encode("glTF texture", e.to_string()))?;
    Ok(out.into_inner())
}

fn pad4(buf: &mut Vec<u8>, byte: u8) {
    while !buf.len().is_multiple_of(4) {
        buf.push(byte);
    }
}

/// The `.glb` bytes of `model` ([`export_glb`] writes them).
pub fn glb_bytes(model: &Model, params: &ExportParams) -> Result<(Vec<u8>, ExportReport), Error> {
    if !(params.albedo_scale.is_finite() && params.albedo_scale > 0.0) {
        return Err(Error::option(
            "albedo_scale",
            format!("must be a positive number, got {}", params.albedo_scale),
        ));
    }
    let atlas = &model.atlas;
    let mesh = &model.mesh;
    let pk = pack(model);
    let (w, h) = (f64::from(pk.width), f64::from(pk.height));
    // Geometry: three vertices per triangle.
    let nt = mesh.triangles.len();
    let mut pos: Vec<f32> = Vec::with_capacity(nt * 9);
    let mut nrm: Vec<f32> = Vec::with_capacity(nt * 9);
    let mut uv: Vec<f32> = Vec::with_capacity(nt * 6);
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for (t, tri) in mesh.triangles.iter().enumerate() {
        let slot = atlas.triangle_slot(t);
        let patch = &atlas.patches[slot.patch as usize];
        let s = f64::from(patch.size);
        let (ox, oy) = pk.origin[slot.patch as usize];
        for (k, &v) in tri.iter().enumerate() {
            let p = mesh.positions[v as usize];
            let n = mesh.normals[v as usize];
            for c in 0..3 {
                let x = p[c] as f32;
                lo[c] = lo[c].min(x);
                hi[c] = hi[c].max(x);
                pos.push(x);
                nrm.push(n[c] as f32);
            }
            let mut b = [0.0; 3];
            b[k] = 1.0;
            let (u, vv) = bary_to_uv(slot, b);
            uv.push(((f64::from(ox) + u * s) / w) as f32);
            uv.push(((f64::from(oy) + vv * s) / h) as f32);
        }
    }
    // Textures.
    let params_map = &model.params;
    let mut clipped = 0usize;
    let used: Vec<bool> = (0..atlas.texel_count)
        .map(|t| atlas.is_texel_used(t))
        .collect();
    for t in (0..atlas.texel_count).filter(|&t| used[t]) {
        if params_map.kd[t]
            .iter()
            .any(|&k| f64::from(k) * params.albedo_scale > 1.0)
        {
            clipped += 1;
        }
    }
    let n_used = used.iter().filter(|&&u| u).count().max(1);
    let base = texture(model, &pk, &|t| {
        params_map.kd[t].map(|k| {
            let a = (f64::from(k) * params.albedo_scale).clamp(0.0, 1.0) as f32;
            crate::io::linear_to_srgb8(a)
        })
    });
    let rough = texture(model, &pk, &|t| {
        // GGX alpha: the stored roughness itself, or the Beckmann-equivalent of sigma.
        let alpha = match params_map.lobe {
            wavetex_reflectance::SpecularModel::Ggx => f64::from(params_map.sigma[t]),
            wavetex_reflectance::SpecularModel::TorranceSparrow => {
                std::f64::consts::SQRT_2 * f64::from(params_map.sigma[t])
            }
        };
        let r = alpha.sqrt().clamp(0.0, 1.0);
        [0, (r * 255.0).round() as u8, 0]
    });
    let base_png = png_bytes(&base)?;
    let rough_png = png_bytes(&rough)?;
    // Binary buffer: positions, normals, texcoords, two PNGs.
    let mut bin: Vec<u8> = Vec::new();
    let mut views = Vec::new();
    let mut push_view = |bin: &mut Vec<u8>, data: &[u8], target: Option<u32>| -> usize {
        pad4(bin, 0);
        let offset = bin.len();
        bin.extend_from_slice(data);
        let mut v = json!({"buffer": 0, "byteOffset": offset, "byteLength": data.len()});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        views.push(v);
        views.len() - 1
    };
    let f32s = |v: &[f32]| -> Vec<u8> { v.iter().flat_map(|x| x.to_le_bytes()).collect() };
    let vp = push_view(&mut bin, &f32s(&pos), Some(34962));
    let vn = push_view(&mut bin, &f32s(&nrm), Some(34962));
    let vt = push_view(&mut bin, &f32s(&uv), Some(34962));
    let vb = push_view(&mut bin, &base_png, None);
    let vr = push_view(&mut bin, &rough_png, None);
    pad4(&mut bin, 0);
    let n_vert = nt * 3;
    let doc = json!({
        "asset": {"version": "2.0", "generator": concat!("wavetex ", env!("CARGO_PKG_VERSION"))},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": "wavetex model"}],
        "meshes": [{"primitives": [{
            "attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2},
            "material": 0,
            "mode": 4
        }]}],
        "materials": [{
            "name": "wavetex reflectance",
            "pbrMetallicRoughness": {
                "baseColorTexture": {"index": 0},
                "metallicFactor": 0.0,
                "roughnessFactor": 1.0,
                "metallicRoughnessTexture": {"index": 1}
            }
        }],
        "samplers": [{"magFilter": 9729, "minFilter": 9729, "wrapS": 33071, "wrapT": 33071}],
        "images": [
            {"bufferView": vb, "mimeType": "image/png", "name": "base colour (K_d)"},
            {"bufferView": vr, "mimeType": "image/png", "name": "roughness (sigma)"}
        ],
        "textures": [{"sampler": 0, "source": 0}, {"sampler": 0, "source": 1}],
        "accessors": [
            {"bufferView": vp, "componentType": 5126, "count": n_vert, "type": "VEC3",
             "min": lo, "max": hi},
            {"bufferView": vn, "componentType": 5126, "count": n_vert, "type": "VEC3"},
            {"bufferView": vt, "componentType": 5126, "count": n_vert, "type": "VEC2"}
        ],
        "bufferViews": views,
        "buffers": [{"byteLength": bin.len()}]
    });
    let mut js = serde_json::to_vec(&doc).map_err(|e| Error::encode("glTF JSON", e.to_string()))?;
    pad4(&mut js, b' ');
    let total = 12 + 8 + js.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(js.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&js);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    let report = ExportReport {
        texture_width: pk.width,
        texture_height: pk.height,
        triangles: nt,
        clipped_fraction: clipped as f64 / n_used as f64,
        bytes: out.len(),
    };
    Ok((out, report))
}

/// Writes `model` as a binary glTF 2.0 file at `path` (atomically: a temporary file beside it,
/// then a rename).
pub fn export_glb(
    model: &Model,
    path: &Path,
    params: &ExportParams,
) -> Result<ExportReport, Error> {
    let (bytes, report) = glb_bytes(model, params)?;
    crate::io::write_atomic(path, &bytes)?;
    Ok(report)
}
