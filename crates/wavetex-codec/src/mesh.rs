//! Mesh codec: triangles through meshopt's index-buffer codec (+ zstd), positions quantised to
//! `bits` per axis within the bounding box and coded with parallelogram prediction and the
//! adaptive range coder ([`crate::rc`]).
//!
//! Two orders:
//! - `reorder = true` (default, much smaller): triangles are reordered for locality
//!   (meshopt's vertex-cache optimiser) and vertices renumbered in first-use order; meshopt may
//!   rotate a triangle's corners (winding kept). [`MeshEncoding`] returns the decoded mesh and the
//!   maps back to the input, so the pipeline builds its atlas on the decoded mesh.
//! - `reorder = false`: vertex order, triangle order and corner order are preserved exactly; the
//!   corner rotation undoing meshopt's is coded per triangle (two adaptive contexts).
//!
//! Positions are visited in triangle order; the first time a vertex appears it is predicted from
//! the triangle's other corners: parallelogram `u + w - o` across an already-seen edge, else the
//! edge midpoint, else the one known corner, else the previous vertex. Residuals per axis are coded
//! as zero flag, sign and adaptive Exp-Golomb magnitude, contexts per prediction kind. Vertices
//! no triangle uses follow in index order, predicted from the previous one.
//!
//! Stream (little-endian): `version u8 = 1 | flags u8 (bit 0: rotations present) | bits u8 |
//! n_vertices u32 | n_triangles u32 | bbox min [f32; 3] | bbox max [f32; 3] | index length u32 |
//! zstd(meshopt index bytes) | rotations length u32 | rotation stream | position stream (rest)`.

use crate::bytes::ByteReader;
use crate::container::decompress_bounded;
use crate::error::{CodecError, Result};
use crate::rc::{Context, Decoder, Encoder, ExpGolomb};
use std::collections::HashMap;

/// Mesh coding parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct MeshParams {
    /// Bits per quantised coordinate (1..=16).
    pub position_bits: u8,
    /// Reorder triangles and vertices for compression (see the module docs).
    pub reorder: bool,
}

impl Default for MeshParams {
    fn default() -> Self {
        MeshParams {
            position_bits: 12,
            reorder: true,
        }
    }
}

/// A decoded mesh.
#[derive(Clone, Debug, PartialEq)]
pub struct DecodedMesh {
    /// Dequantised vertex positions.
    pub positions: Vec<[f32; 3]>,
    /// Triangles, counter-clockwise as given to the encoder.
    pub triangles: Vec<[u32; 3]>,
}

/// What [`encode_mesh`] produces.
#[derive(Clone, Debug)]
pub struct MeshEncoding {
    /// The coded stream.
    pub bytes: Vec<u8>,
    /// Exactly what [`decode_mesh`] returns for `bytes`.
    pub mesh: DecodedMesh,
    /// Decoded vertex `i` is input vertex `vertex_order[i]`.
    pub vertex_order: Vec<u32>,
    /// Decoded triangle `i` is input triangle `triangle_order[i]` (with `reorder`, its corners may
    /// be rotated; the winding is kept).
    pub triangle_order: Vec<u32>,
}

/// Most vertices / triangles a mesh stream may declare.
pub const MAX_ELEMENTS: usize = 1 << 26;
const VERSION: u8 = 1;
const FLAG_ROTATIONS: u8 = 1;

#[derive(Clone, Copy)]
struct Quant {
    min: [f32; 3],
    max: [f32; 3],
    levels: u32,
}

impl Quant {
    fn scale(&self, a: usize) -> f64 {
        let ext = self.max[a] as f64 - self.min[a] as f64;
        if ext > 0.0 {
            ext / self.levels as f64
        } else {
            0.0
        }
    }
    fn quantize(&self, p: &[f32; 3]) -> [i32; 3] {
        let mut q = [0i32; 3];
        for (a, v) in q.iter_mut().enumerate() {
            let s = self.scale(a);
            if s > 0.0 {
                *v = ((p[a] as f64 - self.min[a] as f64) / s)
                    .round()
                    .clamp(0.0, self.levels as f64) as i32;
            }
        }
        q
    }
    fn dequantize(&self, q: &[i32; 3]) -> [f32; 3] {
        let mut p = [0f32; 3];
        for (a, v) in p.iter_mut().enumerate() {
            *v = (self.min[a] as f64 + q[a] as f64 * self.scale(a)) as f32;
        }
        p
    }
}

fn rotate(t: [u32; 3], r: usize) -> [u32; 3] {
    [t[r % 3], t[(r + 1) % 3], t[(r + 2) % 3]]
}

fn make_quant(positions: &[[f32; 3]], bits: u8) -> Result<Quant> {
    if !(1..=16).contains(&bits) {
        return Err(CodecError::invalid(format!(
            "position_bits = {bits} (must be 1..=16)"
        )));
    }
    if positions.iter().flatten().any(|v| !v.is_finite()) {
        return Err(CodecError::invalid("non-finite vertex position"));
    }
    let mut min = [0f32; 3];
    let mut max = [0f32; 3];
    if !positions.is_empty() {
        min = [f32::INFINITY; 3];
        max = [f32::NEG_INFINITY; 3];
        for p in positions {
            for a in 0..3 {
                min[a] = min[a].min(p[a]);
                max[a] = max[a].max(p[a]);
            }
        }
    }
    Ok(Quant {
        min,
        max,
        levels: (1u32 << bits) - 1,
    })
}

/// Residual coder contexts for one prediction kind.
#[derive(Clone, Default)]
struct Residual {
    zero: [Context; 3],
    sign: [Context; 3],
    mag: [ExpGolomb; 3],
}

/// The position predictor shared by encoder and decoder. `pos` holds known quantised positions.
struct Predictor {
    known: Vec<bool>,
    pos: Vec<[i32; 3]>,
    /// Directed edge (a, b) of a processed triangle -> its opposite corner.
    opposite: HashMap<(u32, u32), u32>,
    last: [i32; 3],
    levels: i32,
    /// Residual models per prediction kind.
    models: [Residual; 4],
}

impl Predictor {
    fn new(nv: usize, levels: u32) -> Self {
        let mid = (levels / 2) as i32;
        Predictor {
            known: vec![false; nv],
            pos: vec![[0; 3]; nv],
            opposite: HashMap::new(),
            last: [mid; 3],
            levels: levels as i32,
            models: Default::default(),
        }
    }

    /// Prediction kind and value for corner `k` of `t`.
    fn predict(&self, t: [u32; 3], k: usize) -> (usize, [i32; 3]) {
        let u = t[(k + 1) % 3] as usize;
        let w = t[(k + 2) % 3] as usize;
        let (ku, kw) = (self.known[u], self.known[w]);
        let clamp = |p: [i64; 3]| p.map(|v| v.clamp(0, self.levels as i64) as i32);
        if ku && kw {
            let o = self
                .opposite
                .get(&(w as u32, u as u32))
                .or_else(|| self.opposite.get(&(u as u32, w as u32)));
            let (pu, pw) = (self.pos[u], self.pos[w]);
            if let Some(&o) = o {
                let po = self.pos[o as usize];
                return (
                    0,
                    clamp([0, 1, 2].map(|a| pu[a] as i64 + pw[a] as i64 - po[a] as i64)),
                );
            }
            return (
                1,
                clamp([0, 1, 2].map(|a| (pu[a] as i64 + pw[a] as i64) >> 1)),
            );
        }
        if ku {
            return (2, self.pos[u]);
        }
        if kw {
            return (2, self.pos[w]);
        }
        (3, self.last)
    }

    fn set(&mut self, v: usize, p: [i32; 3]) {
        self.known[v] = true;
        self.pos[v] = p;
        self.last = p;
    }

    fn finish_triangle(&mut self, t: [u32; 3]) {
        for k in 0..3 {
            self.opposite.insert((t[k], t[(k + 1) % 3]), t[(k + 2) % 3]);
        }
    }
}

fn encode_positions(q: &[[i32; 3]], tris: &[[u32; 3]], levels: u32) -> Vec<u8> {
    let mut enc = Encoder::new();
    let mut pr = Predictor::new(q.len(), levels);
    let code = |pr: &mut Predictor, enc: &mut Encoder, v: usize, kind: usize, pred: [i32; 3]| {
        let m = &mut pr.models[kind];
        for a in 0..3 {
            let r = q[v][a] - pred[a];
            enc.bit(&mut m.zero[a], r != 0);
            if r != 0 {
                enc.bit(&mut m.sign[a], r < 0);
                m.mag[a].encode(enc, r.unsigned_abs() - 1);
            }
        }
        pr.set(v, q[v]);
    };
    for &t in tris {
        for k in 0..3 {
            let v = t[k] as usize;
            if !pr.known[v] {
                let (kind, pred) = pr.predict(t, k);
                code(&mut pr, &mut enc, v, kind, pred);
            }
        }
        pr.finish_triangle(t);
    }
    for v in 0..q.len() {
        if !pr.known[v] {
            let pred = pr.last;
            code(&mut pr, &mut enc, v, 3, pred);
        }
    }
    enc.finish()
}

fn decode_positions(
    data: &[u8],
    nv: usize,
    tris: &[[u32; 3]],
    levels: u32,
) -> Result<Vec<[i32; 3]>> {
    let mut dec = Decoder::new(data);
    let mut pr = Predictor::new(nv, levels);
    let lv = levels as i64;
    let read = |pr: &mut Predictor,
                dec: &mut Decoder,
                v: usize,
                kind: usize,
                pred: [i32; 3]|
     -> Result<()> {
        let m = &mut pr.models[kind];
        let mut p = [0i32; 3];
        for a in 0..3 {
            let mut r = 0i64;
            if dec.bit(&mut m.zero[a]) {
                let neg = dec.bit(&mut m.sign[a]);
                let mag = m.mag[a]
                    .decode(dec)
                    .ok_or_else(|| CodecError::corrupt("mesh position residual"))?
                    as i64
                    + 1;
                r = if neg { -mag } else { mag };
            }
            let x = pred[a] as i64 + r;
            if !(0..=lv).contains(&x) {
                return Err(CodecError::corrupt(format!(
                    "mesh vertex {v} coordinate {x} outside 0..={lv}"
                )));
            }
            p[a] = x as i32;
        }
        pr.set(v, p);
        if dec.overrun() > 0 {
            return Err(CodecError::truncated(
                "mesh position stream",
                (data.len() + dec.overrun()) as u64,
                data.len() as u64,
            ));
        }
        Ok(())
    };
    for &t in tris {
        for k in 0..3 {
            let v = t[k] as usize;
            if !pr.known[v] {
                let (kind, pred) = pr.predict(t, k);
                read(&mut pr, &mut dec, v, kind, pred)?;
            }
        }
        pr.finish_triangle(t);
    }
    for v in 0..nv {
        if !pr.known[v] {
            let pred = pr.last;
            read(&mut pr, &mut dec, v, 3, pred)?;
        }
    }
    if !dec.exact_end() {
        return Err(CodecError::corrupt("mesh position stream length"));
    }
    Ok(pr.pos)
}

/// Worst-case size of meshopt's index encoding (from `meshopt_encodeIndexBufferBound`).
fn index_bound(nt: usize, nv: usize) -> usize {
    let mut bits = 1u32;
    while bits < 32 && nv > (1usize << bits) {
        bits += 1;
    }
    let groups = (bits as usize + 1).div_ceil(7);
    2 + nt * 2 + nt * 3 * groups + 16
}

/// Encodes a triangle mesh.
pub fn encode_mesh(
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
    params: &MeshParams,
) -> Result<MeshEncoding> {
    let nv = positions.len();
    let nt = triangles.len();
    if nv > MAX_ELEMENTS || nt > MAX_ELEMENTS {
        return Err(CodecError::limits(format!(
            "{nv} vertices / {nt} triangles (max {MAX_ELEMENTS})"
        )));
    }
    if let Some((i, t)) = triangles
        .iter()
        .enumerate()
        .find(|(_, t)| t.iter().any(|&v| v as usize >= nv))
    {
        return Err(CodecError::invalid(format!(
            "triangle {i} = {t:?} references a vertex >= {nv}"
        )));
    }
    let quant = make_quant(positions, params.position_bits)?;
    let flat_in: Vec<u32> = triangles.iter().flatten().copied().collect();
    // Triangle order (and the map back to the input).
    let (tri_order, flat) = if params.reorder && nt > 0 {
        let opt = meshopt::optimize_vertex_cache(&flat_in, nv);
        let mut by_tri: HashMap<[u32; 3], Vec<u32>> = HashMap::new();
        for (i, t) in triangles.iter().enumerate().rev() {
            by_tri.entry(*t).or_default().push(i as u32);
        }
        let mut order = Vec::with_capacity(nt);
        for t in opt.chunks_exact(3) {
            let id = by_tri
                .get_mut(&[t[0], t[1], t[2]])
                .and_then(|v| v.pop())
                .ok_or_else(|| {
                    CodecError::invalid("meshopt vertex-cache optimiser changed a triangle")
                })?;
            order.push(id);
        }
        (order, opt)
    } else {
        ((0..nt as u32).collect::<Vec<_>>(), flat_in)
    };
    // Vertex order: first use, then unused vertices in input order.
    let (vert_order, flat) = if params.reorder {
        let mut map = vec![u32::MAX; nv];
        let mut order = Vec::with_capacity(nv);
        for &i in &flat {
            if map[i as usize] == u32::MAX {
                map[i as usize] = order.len() as u32;
                order.push(i);
            }
        }
        for (i, m) in map.iter_mut().enumerate() {
            if *m == u32::MAX {
                *m = order.len() as u32;
                order.push(i as u32);
            }
        }
        (
            order,
            flat.iter().map(|&i| map[i as usize]).collect::<Vec<_>>(),
        )
    } else {
        ((0..nv as u32).collect(), flat)
    };
    let ibytes = meshopt::encode_index_buffer(&flat, nv)
        .map_err(|e| CodecError::invalid(format!("meshopt index codec: {e}")))?;
    let back: Vec<u32> = meshopt::decode_index_buffer(&ibytes, flat.len())
        .map_err(|e| CodecError::invalid(format!("meshopt index codec round trip: {e}")))?;
    let izst = crate::container::compress(&ibytes)?;
    let mut tris_out: Vec<[u32; 3]> = back.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect();
    let mut rot = Vec::new();
    if !params.reorder {
        let mut enc = Encoder::new();
        let mut ctx = [Context::new(); 2];
        for (i, (t, d)) in triangles.iter().zip(tris_out.iter_mut()).enumerate() {
            let r = (0..3).find(|&r| rotate(*d, r) == *t).ok_or_else(|| {
                CodecError::invalid(format!("meshopt changed triangle {i} beyond a rotation"))
            })?;
            enc.bit(&mut ctx[0], r != 0);
            if r != 0 {
                enc.bit(&mut ctx[1], r == 2);
            }
            *d = *t;
        }
        rot = enc.finish();
    }
    let q: Vec<[i32; 3]> = vert_order
        .iter()
        .map(|&o| quant.quantize(&positions[o as usize]))
        .collect();
    let pbytes = encode_positions(&q, &tris_out, quant.levels);
    let mut out = Vec::with_capacity(43 + izst.len() + rot.len() + pbytes.len());
    out.push(VERSION);
    out.push(if params.reorder { 0 } else { FLAG_ROTATIONS });
    out.push(params.position_bits);
    out.extend_from_slice(&(nv as u32).to_le_bytes());
    out.extend_from_slice(&(nt as u32).to_le_bytes());
    for v in quant.min.iter().chain(quant.max.iter()) {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&(izst.len() as u32).to_le_bytes());
    out.extend_from_slice(&izst);
    out.extend_from_slice(&(rot.len() as u32).to_le_bytes());
    out.extend_from_slice(&rot);
    out.extend_from_slice(&pbytes);
    let mesh = DecodedMesh {
        positions: q.iter().map(|p| quant.dequantize(p)).collect(),
        triangles: tris_out,
    };
    Ok(MeshEncoding {
        bytes: out,
        mesh,
        vertex_order: vert_order,
        triangle_order: tri_order,
    })
}

/// Decodes a mesh. Declared counts are checked against what the stream's length can hold before
/// allocating (see `docs/FORMAT.md`), and every index against the vertex count. Never panics.
pub fn decode_mesh(data: &[u8]) -> Result<DecodedMesh> {
    let mut c = ByteReader::new(data, "mesh");
    let h = c.take(3, "header")?;
    if h[0] != VERSION {
        return Err(CodecError::corrupt(format!(
            "mesh stream version {} (expected {VERSION})",
            h[0]
        )));
    }
    let flags = h[1];
    if flags & !FLAG_ROTATIONS != 0 {
        return Err(CodecError::corrupt(format!("mesh flags {flags:#04x}")));
    }
    let bits = h[2];
    if !(1..=16).contains(&bits) {
        return Err(CodecError::corrupt(format!("mesh position_bits = {bits}")));
    }
    let nv = c.u32("vertex count")? as usize;
    let nt = c.u32("triangle count")? as usize;
    if nv > MAX_ELEMENTS || nt > MAX_ELEMENTS {
        return Err(CodecError::limits(format!(
            "mesh declares {nv} vertices / {nt} triangles (max {MAX_ELEMENTS})"
        )));
    }
    let mut bb = [0f32; 6];
    for v in bb.iter_mut() {
        *v = f32::from_bits(c.u32("bounding box")?);
    }
    let (min, max) = ([bb[0], bb[1], bb[2]], [bb[3], bb[4], bb[5]]);
    if bb.iter().any(|v| !v.is_finite()) || (0..3).any(|a| min[a] > max[a]) {
        return Err(CodecError::corrupt("mesh bounding box"));
    }
    let ilen = c.u32("index length")? as usize;
    let izst = c.take(ilen, "index bytes")?;
    let rlen = c.u32("rotation length")? as usize;
    let rot = c.take(rlen, "rotation bytes")?;
    let pbytes = &data[c.position()..];
    let ibytes = decompress_bounded(izst, index_bound(nt, nv))?;
    // meshopt's index code spends at least 4 bits per triangle.
    if nt > 2 * ibytes.len() {
        return Err(CodecError::limits(format!(
            "{nt} triangles cannot fit in {} index bytes",
            ibytes.len()
        )));
    }
    // Each vertex costs at least 3 adaptive zero flags; bound loosely by 64 vertices per byte.
    if nv > 64 * (pbytes.len() + 8) {
        return Err(CodecError::limits(format!(
            "{nv} vertices cannot fit in {} position bytes",
            pbytes.len()
        )));
    }
    let flat: Vec<u32> = meshopt::decode_index_buffer(&ibytes, nt * 3)
        .map_err(|e| CodecError::corrupt(format!("mesh index bytes: {e}")))?;
    let mut triangles = Vec::with_capacity(nt);
    let mut dec = Decoder::new(rot);
    let mut ctx = [Context::new(); 2];
    for (i, t) in flat.chunks_exact(3).enumerate() {
        let t = [t[0], t[1], t[2]];
        if t.iter().any(|&v| v as usize >= nv) {
            return Err(CodecError::corrupt(format!(
                "mesh triangle {i} = {t:?} references a vertex >= {nv}"
            )));
        }
        let r = if flags & FLAG_ROTATIONS != 0 && dec.bit(&mut ctx[0]) {
            1 + dec.bit(&mut ctx[1]) as usize
        } else {
            0
        };
        triangles.push(rotate(t, r));
    }
    if flags & FLAG_ROTATIONS != 0 && !dec.exact_end() {
        return Err(CodecError::corrupt("mesh rotation stream length"));
    }
    if flags & FLAG_ROTATIONS == 0 && !rot.is_empty() {
        return Err(CodecError::corrupt(
            "mesh rotation stream present without its flag",
        ));
    }
    let quant = Quant {
        min,
        max,
        levels: (1u32 << bits) - 1,
    };
    let q = decode_positions(pbytes, nv, &triangles, quant.levels)?;
    Ok(DecodedMesh {
        positions: q.iter().map(|p| quant.dequantize(p)).collect(),
        triangles,
    })
}
