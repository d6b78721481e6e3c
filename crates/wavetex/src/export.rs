//! glTF 2.0 export (`wavetex export MODEL.wtex -o model.glb`): the decoded mesh with a UV layout
//! and the reflectance parameter maps as textures, for Blender, three.js, Voyager and the like.
//!
//! Layout: every atlas patch (an `s x s` square of texels, [`wavetex_geometry::Atlas`]) is
//! copied into one texture image with a one-texel gutter that repeats its border texels (so
//! bilinear filtering at a patch edge does not read a neighbour), packed in shelves by size. A
//! patch whose two triangles are not mesh neighbours gets a square per triangle, the other half
//! mirrored from the triangle's own texels, so that a lookup near its diagonal never reads the
//! other triangle (a viewer cannot restrict its filtering to one triangle's texels as wavetex's
//! renderer does).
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
//! - `normalTexture` (linear PNG), for a model with a normal map (`NRML`, `--normals
//!   photometric|auto|FILE`): each texel's normal in the tangent frame a glTF viewer builds at
//!   that point (the interpolated vertex `NORMAL`; the `TANGENT` written per vertex, the
//!   direction of increasing `u` made orthogonal to it; the bitangent `cross(N, T) w`, `w` the
//!   sign that points it along decreasing `v`, glTF's "up"), `0.5 + 0.5 (n.T, n.B, n.N)`.
//!
//! - `KHR_materials_specular`: `specularColorTexture` (sRGB PNG) = the reflectance at normal
//!   incidence `F0` that gives the lobe's peak, [`specular_f0`] (GGX: `K_s` itself; Torrance–
//!   Sparrow: `8 pi sigma^2 K_s`, a Beckmann lobe of slope spread `sqrt(2) sigma` with `G = 1`),
//!   clamped to `[0, 1]`; `specularColorFactor` 25 undoes the extension's dielectric
//!   `((ior - 1) / (ior + 1))^2 = 0.04` (`ior` 1.5), so that a viewer's `F0` is the texture's.
//!
//! Not exported: the view-dependent residual. The per-texel values are those the renderer uses;
//! a viewer's own shading differs from wavetex's renderer.

use std::path::Path;

use nalgebra::Vector3;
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
    /// Whether a normal texture (and vertex tangents) was written: the model has a normal map.
    pub normal_map: bool,
    /// Patches whose two triangles do not share the diagonal, written as a texture square per
    /// triangle (see `Packing`).
    pub split_pairs: usize,
    /// Fraction of used texels whose base colour was clipped at 1 in some channel.
    pub clipped_fraction: f64,
    /// Bytes of the `.glb`.
    pub bytes: usize,
}

/// One square of the texture: a whole patch, or one triangle of a patch whose two triangles do
/// not share its diagonal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Cell {
    patch: u32,
    /// `None`: the whole patch (a joined pair, or a lone triangle); `Some(slot)`: the triangle in
    /// that slot alone, the other half of the square filled from it ([`shown_texel`]).
    only: Option<u8>,
}

/// Where each cell lands in the texture: `(x, y)` of its first texel (inside the gutter).
///
/// A patch whose two triangles are not neighbours on the mesh (an unjoined pair) gets a cell per
/// triangle: a viewer's texture lookup near the diagonal reads texels on both sides of it (a
/// bilinear tap, or a nearest texel across the diagonal on `B`'s side), which for two unrelated
/// triangles puts one triangle's colour along the other's edge: thin coloured lines on the
/// exported model. wavetex's own renderer reads only a triangle's own texels.
struct Packing {
    cells: Vec<Cell>,
    origin: Vec<(u32, u32)>,
    /// Per patch, its first cell (an unjoined pair's `B` is the next one).
    first_cell: Vec<u32>,
    width: u32,
    height: u32,
}

impl Packing {
    /// The texture origin of the cell holding the triangle in `slot`.
    fn origin_of(&self, slot: &wavetex_geometry::atlas::TriSlot) -> (u32, u32) {
        let first = self.first_cell[slot.patch as usize] as usize;
        let c = if self.cells[first].only.is_some() {
            first + usize::from(slot.slot)
        } else {
            first
        };
        self.origin[c]
    }
}

/// Whether `patch` holds two triangles that do not share its diagonal.
fn is_unjoined_pair(model: &Model, patch: &wavetex_geometry::atlas::Patch) -> bool {
    patch.tris[1] != u32::MAX
        && (patch.tris[0] as usize) < model.atlas.triangle_count()
        && !model.atlas.triangle_slot(patch.tris[0] as usize).joined
}

/// Shelf packing of the cells (largest first), each with a one-texel gutter.
fn pack(model: &Model) -> Packing {
    let patches = &model.atlas.patches;
    let mut cells = Vec::with_capacity(patches.len());
    let mut first_cell = Vec::with_capacity(patches.len());
    for (p, patch) in patches.iter().enumerate() {
        first_cell.push(cells.len() as u32);
        if is_unjoined_pair(model, patch) {
            cells.push(Cell {
                patch: p as u32,
                only: Some(0),
            });
            cells.push(Cell {
                patch: p as u32,
                only: Some(1),
            });
        } else {
            cells.push(Cell {
                patch: p as u32,
                only: None,
            });
        }
    }
    let size = |c: &Cell| patches[c.patch as usize].size;
    let area: u64 = cells
        .iter()
        .map(|c| u64::from(size(c) + 2) * u64::from(size(c) + 2))
        .sum();
    let max_cell = cells.iter().map(|c| size(c) + 2).max().unwrap_or(3);
    let width = ((area as f64 * 1.1).sqrt().ceil() as u32)
        .max(max_cell)
        .next_power_of_two()
        .max(64);
    let mut order: Vec<usize> = (0..cells.len()).collect();
    order.sort_by_key(|&i| (std::cmp::Reverse(size(&cells[i])), i));
    let mut origin = vec![(0u32, 0u32); cells.len()];
    let (mut x, mut y, mut shelf) = (0u32, 0u32, 0u32);
    for i in order {
        let cell = size(&cells[i]) + 2;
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
        cells,
        origin,
        first_cell,
        width,
        height: (y + shelf).max(1),
    }
}

/// The texel whose value texture pixel `(i, j)` of `cell` shows: the texel itself where it
/// belongs to the cell's triangle(s); otherwise its mirror image across the diagonal, a texel of
/// the triangle (for the unused half of a lone triangle's patch, and the other triangle's half
/// in an unjoined pair's cell), or for `B`'s cell on the diagonal itself (texels that belong to
/// `A`) the next texel of `B` along the row or column. Otherwise bilinear filtering along the
/// triangle's edge reads values that are not the triangle's: lines on the exported model.
fn shown_texel(
    model: &Model,
    patch: &wavetex_geometry::atlas::Patch,
    only: Option<u8>,
    i: i64,
    j: i64,
) -> usize {
    let s = patch.size as i64;
    let at = |i: i64, j: i64| patch.first_texel + (j * s + i) as usize;
    let owner = match only {
        Some(k) => patch.tris[usize::from(k)],
        None => u32::MAX,
    };
    let belongs = |t: usize| match only {
        Some(_) => model.atlas.texel_triangle(t) == owner,
        None => model.atlas.is_texel_used(t),
    };
    let t = at(i, j);
    if belongs(t) || s < 2 {
        return t;
    }
    let m = at(s - 1 - j, s - 1 - i);
    if belongs(m) {
        return m;
    }
    for (ni, nj) in [(i + 1, j), (i, j + 1)] {
        if ni < s && nj < s && belongs(at(ni, nj)) {
            return at(ni, nj);
        }
    }
    t
}

/// Calls `cell(x, y, texel)` for every texture pixel a cell covers, its gutter included (a
/// gutter pixel repeats the cell's border texel), with the texel it shows ([`shown_texel`]).
fn for_each_cell(model: &Model, pk: &Packing, mut cell: impl FnMut(u32, u32, usize)) {
    for (c, cl) in pk.cells.iter().enumerate() {
        let patch = &model.atlas.patches[cl.patch as usize];
        let s = patch.size as i64;
        let (ox, oy) = pk.origin[c];
        for j in -1..=s {
            for i in -1..=s {
                let (ci, cj) = (i.clamp(0, s - 1), j.clamp(0, s - 1));
                let t = shown_texel(model, patch, cl.only, ci, cj);
                cell((i64::from(ox) + i) as u32, (i64::from(oy) + j) as u32, t);
            }
        }
    }
}

/// Fills an RGB8 texture with one value per texel (`value(texel) -> [u8; 3]`), gutters repeating
/// the patch border.
fn texture(model: &Model, pk: &Packing, value: &dyn Fn(usize) -> [u8; 3]) -> image::RgbImage {
    let mut img = image::RgbImage::new(pk.width, pk.height);
    for_each_cell(model, pk, |x, y, t| {
        img.put_pixel(x, y, image::Rgb(value(t)))
    });
    img
}

/// [`texture`] of linear floats for the EXR maps, as a [`crate::Rendered`] image: coverage 1
/// on every patch texel and gutter, 0 on the texture's unused area.
fn float_texture(
    model: &Model,
    pk: &Packing,
    value: &dyn Fn(usize) -> [f32; 3],
) -> crate::Rendered {
    let (w, h) = (pk.width as usize, pk.height as usize);
    let mut rgb = vec![[0.0f32; 3]; w * h];
    let mut alpha = vec![0.0f32; w * h];
    for_each_cell(model, pk, |x, y, t| {
        let at = y as usize * w + x as usize;
        rgb[at] = value(t);
        alpha[at] = 1.0;
    });
    crate::Rendered {
        width: pk.width,
        height: pk.height,
        rgb,
        alpha,
    }
}

/// The parameter maps as linear float OpenEXR images in the `.glb`'s texture layout
/// ([`glb_bytes`]; `wavetex export --maps DIR`), each written atomically into `dir` (created
/// if missing): `kd.exr` (`K_d`), `ks.exr` (`K_s`), `sigma.exr` (the lobe width in all three
/// channels: `sigma` of Torrance–Sparrow or GGX's `alpha`) and, for a model with a normal map,
/// `normal.exr` (unit normals in the model's frame, not the tangent space of the `.glb`'s
/// normal texture). Alpha is 1 on the patches and their gutters. Returns the files written.
pub fn write_maps(model: &Model, dir: &Path) -> Result<Vec<std::path::PathBuf>, Error> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let pk = pack(model);
    let p = &model.params;
    let mut maps: Vec<(&str, crate::Rendered)> = vec![
        ("kd.exr", float_texture(model, &pk, &|t| p.kd[t])),
        ("ks.exr", float_texture(model, &pk, &|t| p.ks[t])),
        ("sigma.exr", float_texture(model, &pk, &|t| [p.sigma[t]; 3])),
    ];
    if p.normals.len() == model.atlas.texel_count && !p.normals.is_empty() {
        maps.push((
            "normal.exr",
            float_texture(model, &pk, &|t| {
                let n = p.normals[t].try_normalize(1e-12).unwrap_or(Vector3::z());
                [n.x as f32, n.y as f32, n.z as f32]
            }),
        ));
    }
    let mut written = Vec::new();
    for (name, img) in maps {
        let path = dir.join(name);
        crate::io::write_rendered_exr(&path, &img, false)?;
        written.push(path);
    }
    Ok(written)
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
    let mut frames: Vec<(Vector3<f64>, f64)> = Vec::with_capacity(nt);
    for (t, tri) in mesh.triangles.iter().enumerate() {
        let slot = atlas.triangle_slot(t);
        let patch = &atlas.patches[slot.patch as usize];
        let s = f64::from(patch.size);
        let (ox, oy) = pk.origin_of(slot);
        let tex = |k: usize| {
            let mut b = [0.0; 3];
            b[k] = 1.0;
            let (u, v) = bary_to_uv(slot, b);
            ((f64::from(ox) + u * s) / w, (f64::from(oy) + v * s) / h)
        };
        frames.push(tangent_frame(
            tri.map(|v| mesh.positions[v as usize]),
            [tex(0), tex(1), tex(2)],
        ));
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
    // One handedness per patch, its first triangle's (both triangles map with one orientation;
    // a mixed pair would break the frame's continuity across the diagonal).
    for t in 0..nt {
        let slot = atlas.triangle_slot(t);
        let first = atlas.patches[slot.patch as usize].tris[0] as usize;
        if first < nt {
            frames[t].1 = frames[first].1;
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
    let spec = texture(model, &pk, &|t| {
        specular_f0(params_map.lobe, params_map.ks[t], params_map.sigma[t])
            .map(|f| crate::io::linear_to_srgb8(f.clamp(0.0, 1.0) as f32))
    });
    let base_png = png_bytes(&base)?;
    let rough_png = png_bytes(&rough)?;
    let spec_png = png_bytes(&spec)?;
    // The normal map, in each texel's tangent frame (module doc), and the vertex tangents.
    let normals = &params_map.normals;
    let has_normals = normals.len() == atlas.texel_count && atlas.texel_count > 0;
    // Per triangle corner, its vertex tangent: the triangle's own, or, at a vertex the two
    // triangles of a patch share (the diagonal), their mean, so that the frame a viewer
    // interpolates is continuous across the diagonal, where bilinear filtering mixes the two
    // triangles' texels. The sign is the patch's (its two triangles map with one orientation).
    let corner_tangents: Vec<[Vector3<f64>; 3]> = if has_normals {
        mesh.triangles
            .iter()
            .enumerate()
            .map(|(t, tri)| {
                let slot = atlas.triangle_slot(t);
                let patch = &atlas.patches[slot.patch as usize];
                let partner = patch.tris[1 - slot.slot as usize];
                let other = (slot.joined && (partner as usize) < nt)
                    .then(|| (mesh.triangles[partner as usize], frames[partner as usize].0));
                let (own, sign) = frames[t];
                tri.map(|v| {
                    let mut tg = own;
                    if let Some((ptri, ptan)) = other {
                        if ptri.contains(&v) {
                            tg = (own + ptan).try_normalize(1e-12).unwrap_or(own);
                        }
                    }
                    tangent_basis(&mesh.normals[v as usize], &tg, sign).0
                })
            })
            .collect()
    } else {
        Vec::new()
    };
    // The normal map, in each texel's tangent frame (module doc): the corner tangents
    // interpolated at the texel, as the viewer does.
    let normal_png = if has_normals {
        let img = texture(model, &pk, &|t| {
            let tri = atlas.texel_triangle(t) as usize;
            let (Some(&(_, sign)), Some(corners)) = (frames.get(tri), corner_tangents.get(tri))
            else {
                return [128, 128, 255];
            };
            let b = atlas.texel_barycentric(t);
            let tangent = corners[0] * b[0] + corners[1] * b[1] + corners[2] * b[2];
            let n_geo = atlas.texel_normal(t);
            let (tn, bn) = tangent_basis(&n_geo, &tangent, sign);
            let n = normals[t].try_normalize(1e-12).unwrap_or(n_geo);
            let n_geo = n_geo.try_normalize(1e-12).unwrap_or(n);
            [n.dot(&tn), n.dot(&bn), n.dot(&n_geo)]
                .map(|c| ((0.5 + 0.5 * c.clamp(-1.0, 1.0)) * 255.0).round() as u8)
        });
        Some(png_bytes(&img)?)
    } else {
        None
    };
    let mut tan: Vec<f32> = Vec::new();
    if has_normals {
        tan.reserve(nt * 12);
        for (t, corners) in corner_tangents.iter().enumerate() {
            let sign = frames[t].1 as f32;
            for tv in corners {
                tan.extend([tv.x as f32, tv.y as f32, tv.z as f32, sign]);
            }
        }
    }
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
    let vs = push_view(&mut bin, &spec_png, None);
    let vtan = has_normals.then(|| push_view(&mut bin, &f32s(&tan), Some(34962)));
    let vnrm = normal_png
        .as_ref()
        .map(|png| push_view(&mut bin, png, None));
    pad4(&mut bin, 0);
    let n_vert = nt * 3;
    let mut doc = json!({
        "asset": {"version": "2.0", "generator": concat!("wavetex ", env!("CARGO_PKG_VERSION"))},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": "wavetex model"}],
        "meshes": [{"primitives": [{
            "attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2},
            "material": 0,
            "mode": 4
        }]}],
        "extensionsUsed": ["KHR_materials_specular"],
        "materials": [{
            "name": "wavetex reflectance",
            "pbrMetallicRoughness": {
                "baseColorTexture": {"index": 0},
                "metallicFactor": 0.0,
                "roughnessFactor": 1.0,
                "metallicRoughnessTexture": {"index": 1}
            },
            "extensions": {"KHR_materials_specular": {
                "specularFactor": 1.0,
                "specularColorFactor": [25.0, 25.0, 25.0],
                "specularColorTexture": {"index": 2}
            }}
        }],
        "samplers": [{"magFilter": 9729, "minFilter": 9729, "wrapS": 33071, "wrapT": 33071}],
        "images": [
            {"bufferView": vb, "mimeType": "image/png", "name": "base colour (K_d)"},
            {"bufferView": vr, "mimeType": "image/png", "name": "roughness (sigma)"},
            {"bufferView": vs, "mimeType": "image/png", "name": "specular F0 (K_s, sigma)"}
        ],
        "textures": [
            {"sampler": 0, "source": 0},
            {"sampler": 0, "source": 1},
            {"sampler": 0, "source": 2}
        ],
        "accessors": [
            {"bufferView": vp, "componentType": 5126, "count": n_vert, "type": "VEC3",
             "min": lo, "max": hi},
            {"bufferView": vn, "componentType": 5126, "count": n_vert, "type": "VEC3"},
            {"bufferView": vt, "componentType": 5126, "count": n_vert, "type": "VEC2"}
        ],
        "bufferViews": views,
        "buffers": [{"byteLength": bin.len()}]
    });
    if let (Some(vtan), Some(vnrm)) = (vtan, vnrm) {
        doc["accessors"].as_array_mut().expect("accessors").push(
            json!({"bufferView": vtan, "componentType": 5126, "count": n_vert, "type": "VEC4"}),
        );
        doc["meshes"][0]["primitives"][0]["attributes"]["TANGENT"] = json!(3);
        doc["images"]
            .as_array_mut()
            .expect("images")
            .push(json!({"bufferView": vnrm, "mimeType": "image/png", "name": "normals (NRML)"}));
        doc["textures"]
            .as_array_mut()
            .expect("textures")
            .push(json!({"sampler": 0, "source": 3}));
        doc["materials"][0]["normalTexture"] = json!({"index": 3});
    }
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
        normal_map: has_normals,
        split_pairs: pk.cells.iter().filter(|c| c.only == Some(1)).count(),
        clipped_fraction: clipped as f64 / n_used as f64,
        bytes: out.len(),
    };
    Ok((out, report))
}

/// The reflectance at normal incidence `F0` of a texel's specular lobe, per channel (module
/// doc): GGX's `K_s` is `F0`; a Torrance–Sparrow lobe `K_s exp(-alpha^2 / (2 sigma^2)) /
/// cos(theta_r)` has the peak of a Beckmann microfacet lobe of slope spread `m = sqrt(2) sigma`
/// (`D(0) = 1 / (pi m^2)`, shadowing 1) with `F0 = 4 pi m^2 K_s = 8 pi sigma^2 K_s`.
pub fn specular_f0(lobe: wavetex_reflectance::SpecularModel, ks: [f32; 3], sigma: f32) -> [f64; 3] {
    let scale = match lobe {
        wavetex_reflectance::SpecularModel::Ggx => 1.0,
        wavetex_reflectance::SpecularModel::TorranceSparrow => {
            8.0 * std::f64::consts::PI * f64::from(sigma) * f64::from(sigma)
        }
    };
    ks.map(|k| f64::from(k) * scale)
}

/// A triangle's tangent (the direction of increasing texture `u` on its plane, unit) and the
/// handedness `w` (+1 or -1) that makes `cross(n, tangent) w` point along decreasing texture `v`
/// (glTF's texture "up"), from its corners `p` and their texture coordinates `uv`. A triangle
/// without a usable texture mapping gets an edge direction and +1.
fn tangent_frame(p: [nalgebra::Point3<f64>; 3], uv: [(f64, f64); 3]) -> (Vector3<f64>, f64) {
    let (e1, e2) = (p[1] - p[0], p[2] - p[0]);
    let (du1, dv1) = (uv[1].0 - uv[0].0, uv[1].1 - uv[0].1);
    let (du2, dv2) = (uv[2].0 - uv[0].0, uv[2].1 - uv[0].1);
    let det = du1 * dv2 - du2 * dv1;
    let fallback = || (e1.try_normalize(1e-300).unwrap_or(Vector3::x()), 1.0);
    if !(det.is_finite() && det != 0.0) {
        return fallback();
    }
    let dp_du = (e1 * dv2 - e2 * dv1) / det;
    let dp_dv = (e2 * du1 - e1 * du2) / det;
    let Some(tangent) = dp_du.try_normalize(1e-300) else {
        return fallback();
    };
    let face = e1.cross(&e2);
    let sign = if face.cross(&tangent).dot(&-dp_dv) < 0.0 {
        -1.0
    } else {
        1.0
    };
    (tangent, sign)
}

/// The unit tangent and bitangent a glTF viewer builds at a point with normal `n` from the
/// triangle's `tangent` and handedness `sign`: the tangent made orthogonal to `n`, and
/// `cross(n, t) sign`.
fn tangent_basis(
    n: &Vector3<f64>,
    tangent: &Vector3<f64>,
    sign: f64,
) -> (Vector3<f64>, Vector3<f64>) {
    let n = n.try_normalize(1e-300).unwrap_or(Vector3::z());
    let t = (tangent - n * n.dot(tangent))
        .try_normalize(1e-12)
        .unwrap_or_else(|| {
            n.cross(&Vector3::x())
                .try_normalize(1e-12)
                .unwrap_or(Vector3::y())
        });
    (t, n.cross(&t) * sign)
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
