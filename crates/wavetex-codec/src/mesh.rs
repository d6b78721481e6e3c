//! Mesh codec: connectivity by a face traversal in the Edgebreaker / cut-border class, positions
//! quantised to `position_bits` per axis within the bounding box and coded with multi-parallelogram
//! prediction; everything through the adaptive binary range coder ([`crate::rc`]).
//!
//! **Connectivity.** Two triangles are *paired* across an edge when it is used exactly twice, in
//! opposite directions, by distinct triangles and has distinct ends (the manifold case); every
//! other edge (boundary, hole, non-manifold, inconsistently oriented, degenerate) is a cut. The
//! encoder grows each connected component from a seed triangle by a depth-first traversal over
//! paired edges. Encoder and decoder keep the same state: the triangles decoded so far and a stack
//! of their edges. An edge popped from the stack is skipped without a bit when its reverse
//! half-edge is already decoded; otherwise one bit says whether an undecoded triangle lies across
//! it. For that triangle only its third corner `c` is coded, as one symbol:
//! - *new* (`C` in Edgebreaker): the next vertex id (vertices are numbered in first-use order);
//! - *list* (`L`, `R`, `E`): an entry of the candidate list: the vertices `z` with an open
//!   half-edge `z -> x` or `y -> z` next to the gate `x -> y` (open: decoded, its reverse not,
//!   not declared a boundary), in a fixed order; an `E` closes both sides and is a 1-entry list;
//! - *explicit* (`S` and non-manifold joins): an earlier vertex id, as a distance back.
//!
//! Seeds code their three corners as *new* or *explicit*, so components sharing vertices,
//! non-manifold fans and degenerate triangles need no special path. Contexts: the symbol's
//! context depends on which of the two candidate sides exist and on the previous symbol.
//!
//! **Positions.** Vertices are coded in id order after the whole connectivity, so every triangle
//! is known: vertex `v` is predicted by the mean of all parallelograms `p + q - o` over its
//! triangles `(v, p, q)` with `p, q < v` and a triangle `(q, p, o)` with `o < v`
//! (multi-parallelogram); without one, by the mean of its earlier neighbours; without those, by
//! the previous vertex (the box centre for the first). Residuals per axis: zero flag, sign and
//! adaptive Exp-Golomb magnitude, with contexts by prediction kind, by the log2 of the local edge
//! length and by the previous axis's residual.
//!
//! The decoded mesh (vertices renumbered, triangles reordered, corners rotated; winding kept) is
//! authoritative: [`MeshEncoding`] returns it with the maps back to the input. Unused vertices
//! follow the used ones in input order.
//!
//! Stream (little-endian): `version u8 = 2 | bits u8 | n_vertices u32 | n_triangles u32 |
//! bbox min [f32; 3] | bbox max [f32; 3] | connectivity length u32 | connectivity stream |
//! position stream (rest)`.

use crate::error::{CodecError, Result};
use crate::limits::Limits;
use crate::rc::{Context, Decoder, Encoder, ExpGolomb};
use std::collections::{HashMap, HashSet};

/// Mesh coding parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct MeshParams {
    /// Bits per quantised coordinate (1..=16).
    pub position_bits: u8,
}

impl Default for MeshParams {
    fn default() -> Self {
        MeshParams { position_bits: 12 }
    }
}

/// A decoded mesh.
#[derive(Clone, Debug, PartialEq)]
pub struct DecodedMesh {
    /// Dequantised vertex positions.
    pub positions: Vec<[f32; 3]>,
    /// Triangles, with the winding the encoder was given.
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
    /// Decoded triangle `i` is input triangle `triangle_order[i]`, its corners possibly rotated
    /// (the winding is kept).
    pub triangle_order: Vec<u32>,
}

/// Most vertices / triangles a mesh stream may declare.
pub const MAX_ELEMENTS: usize = 1 << 26;
const VERSION: u8 = 2;
const HEADER: usize = 2 + 4 + 4 + 24 + 4;
/// Floor of the contexts coded once per triangle (the *new* flag) and once per vertex (the first
/// zero flag): each costs at least `-log2(1 - 1/8)` = 0.193 bits, so a stream of `n` bytes holds
/// at most `8 n / 0.193 < 42 n` triangles or vertices; the decoder checks the declared counts
/// against that before allocating (real meshes: about 7 triangles per connectivity byte).
const FLOOR: u16 = 4096;
/// Most triangles (or vertices) one byte of a connectivity (position) stream can hold.
pub const PER_BYTE: usize = 42;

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

fn make_quant(positions: &[[f32; 3]], bits: u8) -> Result<Quant> {
    if !(1..=16).contains(&bits) {
        return Err(CodecError::invalid(format!(
            "position_bits = {bits} (must be 1..=16)"
        )));
    }
    if let Some(i) = positions
        .iter()
        .position(|p| p.iter().any(|v| !v.is_finite()))
    {
        return Err(CodecError::invalid(format!(
            "vertex {i}: non-finite position {:?}",
            positions[i]
        )));
    }
    let mut min = [f32::INFINITY; 3];
    let mut max = [f32::NEG_INFINITY; 3];
    for p in positions {
        for a in 0..3 {
            min[a] = min[a].min(p[a]);
            max[a] = max[a].max(p[a]);
        }
    }
    Ok(Quant {
        min,
        max,
        levels: (1u32 << bits) - 1,
    })
}

/// The positions as [`encode_mesh`] with `params` will store them: quantised to
/// `position_bits` per axis within their bounding box and dequantised, without coding the
/// connectivity. Lets a reader check, before a build, that the mesh survives quantisation (a
/// single vertex far away stretches the box until every other triangle collapses). Errors as
/// [`encode_mesh`]'s for non-finite positions or bits outside 1..=16.
pub fn quantized_positions(positions: &[[f32; 3]], params: &MeshParams) -> Result<Vec<[f32; 3]>> {
    let quant = make_quant(positions, params.position_bits)?;
    Ok(positions
        .iter()
        .map(|p| quant.dequantize(&quant.quantize(p)))
        .collect())
}

/// Symbol I/O shared by encoder and decoder: the encoder writes the value it is given and returns
/// it, the decoder ignores it and returns what it reads.
trait Io {
    fn bit(&mut self, ctx: &mut Context, b: bool) -> bool;
    fn eg(&mut self, eg: &mut ExpGolomb, v: u32) -> Result<u32>;
    fn bypass(&mut self, b: bool) -> bool;
    /// Fails once the decoder has read past the end of its input.
    fn check(&self, what: &str) -> Result<()>;
}

impl Io for Encoder {
    fn bit(&mut self, ctx: &mut Context, b: bool) -> bool {
        Encoder::bit(self, ctx, b);
        b
    }
    fn eg(&mut self, eg: &mut ExpGolomb, v: u32) -> Result<u32> {
        eg.encode(self, v);
        Ok(v)
    }
    fn bypass(&mut self, b: bool) -> bool {
        Encoder::bypass(self, b);
        b
    }
    fn check(&self, _: &str) -> Result<()> {
        Ok(())
    }
}

struct Dec<'a> {
    d: Decoder<'a>,
    len: usize,
}

impl Io for Dec<'_> {
    fn bit(&mut self, ctx: &mut Context, _: bool) -> bool {
        self.d.bit(ctx)
    }
    fn eg(&mut self, eg: &mut ExpGolomb, _: u32) -> Result<u32> {
        eg.decode(&mut self.d)
            .ok_or_else(|| CodecError::corrupt("mesh stream: Exp-Golomb prefix too long"))
    }
    fn bypass(&mut self, _: bool) -> bool {
        self.d.bypass()
    }
    fn check(&self, what: &str) -> Result<()> {
        if self.d.overrun() > 0 {
            return Err(CodecError::truncated(
                format!("mesh {what}"),
                (self.len + self.d.overrun()) as u64,
                self.len as u64,
            ));
        }
        Ok(())
    }
}

/// How the third corner of a triangle is coded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Sym {
    New,
    List(usize),
    /// An earlier vertex id.
    Explicit(u32),
}

/// Adaptive models of the connectivity stream.
struct ConnModels {
    /// New flag by (left side exists, right side exists, previous symbol).
    new: [Context; 16],
    in_list: [Context; 4],
    index: [[Context; 4]; 2],
    explicit: ExpGolomb,
    neighbour: [Context; 2],
    prev: usize,
    prev_nb: usize,
}

impl ConnModels {
    fn new() -> Self {
        ConnModels {
            new: [Context::with_floor(FLOOR); 16],
            in_list: [Context::new(); 4],
            index: [[Context::new(); 4]; 2],
            explicit: ExpGolomb::default(),
            neighbour: [Context::new(); 2],
            prev: 3,
            prev_nb: 1,
        }
    }

    /// Codes whether an undecoded triangle lies across a popped edge.
    fn neighbour<I: Io>(&mut self, io: &mut I, b: bool) -> bool {
        let b = io.bit(&mut self.neighbour[self.prev_nb], b);
        self.prev_nb = b as usize;
        b
    }

    /// Codes a corner symbol; `sides` = (left candidates exist, right candidates exist),
    /// `list_len` candidates in all, `known` vertices so far.
    fn sym<I: Io>(
        &mut self,
        io: &mut I,
        s: Sym,
        sides: (bool, bool),
        list_len: usize,
        known: u32,
    ) -> Result<Sym> {
        let ctx = (sides.0 as usize) * 8 + (sides.1 as usize) * 4 + self.prev;
        let out = if io.bit(&mut self.new[ctx], s == Sym::New) {
            Sym::New
        } else if list_len > 0
            && io.bit(
                &mut self.in_list[list_len.min(4) - 1],
                matches!(s, Sym::List(_)),
            )
        {
            let want = if let Sym::List(i) = s { i } else { 0 };
            let set = (list_len > 2) as usize;
            let mut i = 0;
            while i + 1 < list_len && io.bit(&mut self.index[set][i.min(3)], want > i) {
                i += 1;
            }
            Sym::List(i)
        } else {
            let want = if let Sym::Explicit(c) = s {
                known.wrapping_sub(1).wrapping_sub(c)
            } else {
                0
            };
            let d = io.eg(&mut self.explicit, want)?;
            if d >= known {
                return Err(CodecError::corrupt(format!(
                    "mesh connectivity: vertex reference {d} back of {known} known vertices"
                )));
            }
            Sym::Explicit(known - 1 - d)
        };
        self.prev = match out {
            Sym::New => 0,
            Sym::List(0) => 1,
            Sym::List(_) => 2,
            Sym::Explicit(_) => 3,
        };
        Ok(out)
    }
}

/// Traversal state shared by encoder and decoder, in decoded vertex ids.
struct Traversal {
    tris: Vec<[u32; 3]>,
    /// Decoded half-edges and how often each occurs.
    half: HashMap<(u32, u32), u32>,
    /// Half-edges declared to have no undecoded triangle across.
    boundary: HashSet<(u32, u32)>,
    /// Per vertex: ends of its decoded outgoing half-edges, starts of its incoming ones.
    out: Vec<Vec<u32>>,
    inc: Vec<Vec<u32>>,
    /// (triangle, edge) pending.
    stack: Vec<(u32, u8)>,
    known: u32,
}

impl Traversal {
    fn new(nt_hint: usize) -> Self {
        Traversal {
            tris: Vec::with_capacity(nt_hint),
            half: HashMap::with_capacity(nt_hint * 3),
            boundary: HashSet::new(),
            out: Vec::new(),
            inc: Vec::new(),
            stack: Vec::new(),
            known: 0,
        }
    }

    fn new_vertex(&mut self) -> u32 {
        self.out.push(Vec::new());
        self.inc.push(Vec::new());
        self.known += 1;
        self.known - 1
    }

    fn open(&self, u: u32, v: u32) -> bool {
        !self.half.contains_key(&(v, u)) && !self.boundary.contains(&(u, v))
    }

    /// The candidate list for the third corner across gate `x -> y` of a triangle with third
    /// corner `w` (excluded: it is open next to the gate by construction), and which sides exist.
    fn candidates(&self, x: u32, y: u32, w: u32) -> (Vec<u32>, (bool, bool)) {
        let mut list: Vec<u32> = Vec::new();
        let mut left = false;
        for &z in &self.inc[x as usize] {
            if z != w && self.open(z, x) && !list.contains(&z) {
                list.push(z);
                left = true;
            }
        }
        let mut right = false;
        for &z in &self.out[y as usize] {
            if z != w && self.open(y, z) {
                right = true;
                if !list.contains(&z) {
                    list.push(z);
                }
            }
        }
        (list, (left, right))
    }

    fn add(&mut self, t: [u32; 3]) {
        let id = self.tris.len() as u32;
        self.tris.push(t);
        for k in 0..3 {
            let (u, v) = (t[k], t[(k + 1) % 3]);
            let n = self.half.entry((u, v)).or_insert(0);
            *n += 1;
            if *n == 1 {
                self.out[u as usize].push(v);
                self.inc[v as usize].push(u);
            }
        }
        // Edge 0 is the gate for traversed triangles; edge 1 is popped first (measured smaller
        // than edge 2 first on every figure mesh).
        for k in [0u8, 2, 1] {
            self.stack.push((id, k));
        }
    }

    /// Pops the next edge that needs a neighbour bit: `Some((triangle, edge))`, or `None` when
    /// the stack is empty.
    fn pop(&mut self) -> Option<(u32, u8)> {
        while let Some((t, k)) = self.stack.pop() {
            let tr = self.tris[t as usize];
            let (x, y) = (tr[k as usize], tr[(k as usize + 1) % 3]);
            if !self.half.contains_key(&(y, x)) && !self.boundary.contains(&(x, y)) {
                return Some((t, k));
            }
        }
        None
    }

    /// Edge `k` of triangle `t` and the corner opposite it.
    fn edge(&self, t: u32, k: u8) -> (u32, u32, u32) {
        let tr = self.tris[t as usize];
        let k = k as usize;
        (tr[k], tr[(k + 1) % 3], tr[(k + 2) % 3])
    }
}

/// Per-axis residual models.
#[derive(Clone, Default)]
struct Residual {
    zero: [Context; 3],
    mag: [Mag; 3],
}

/// Longest magnitude prefix: residuals stay below `2^16`.
const MAG_PREFIX: usize = 17;

/// An Exp-Golomb code whose prefix and two leading suffix bits are context-coded (the rest
/// bypass): residual magnitudes are far from uniform within an octave.
#[derive(Clone, Default)]
struct Mag {
    prefix: [Context; MAG_PREFIX],
    first: [Context; MAG_PREFIX],
    second: [[Context; 2]; MAG_PREFIX],
}

impl Mag {
    fn code<I: Io>(&mut self, io: &mut I, v: u32) -> Result<u32> {
        let x = v as u64 + 1;
        let want = 64 - x.leading_zeros() as usize;
        let mut k = 1usize;
        while io.bit(&mut self.prefix[k - 1], want > k) {
            k += 1;
            if k > MAG_PREFIX {
                return Err(CodecError::corrupt(
                    "mesh position residual prefix too long",
                ));
            }
        }
        let n = k - 1;
        let mut r = 1u64;
        for i in (0..n).rev() {
            let b = (x >> i) & 1 == 1;
            let got = if i + 1 == n {
                io.bit(&mut self.first[k - 1], b)
            } else if i + 2 == n {
                io.bit(&mut self.second[k - 1][(r & 1) as usize], b)
            } else {
                io.bypass(b)
            };
            r = (r << 1) | got as u64;
        }
        Ok((r - 1) as u32)
    }
}

/// Prediction kinds: 0 = mean of earlier neighbours, 1..=3 = one, two, three or more
/// parallelograms, 4 = the previous vertex.
const KINDS: usize = 5;

/// Residual models. Measured on the fixture and synthetic meshes (a few thousand vertices), more
/// contexts (by edge-length class, by the previous axis's residual, per parallelogram count) cost
/// more in learning than they gain.
struct PosModels {
    /// Magnitudes: 0 for neighbour means, 1 for everything else.
    m: [Residual; 2],
    /// Signs by kind, axis and the sign of the neighbours' normal on that axis (a parallelogram
    /// lies in its neighbour's plane; the surface curves away from it).
    sign: Vec<Context>,
}

impl PosModels {
    fn new() -> Self {
        let mut r = Residual::default();
        r.zero[0] = Context::with_floor(FLOOR);
        PosModels {
            m: [r.clone(), r],
            sign: vec![Context::new(); KINDS * 9],
        }
    }

    fn code<I: Io>(
        &mut self,
        io: &mut I,
        kind: usize,
        normal: [usize; 3],
        r: [i32; 3],
    ) -> Result<[i32; 3]> {
        let m = &mut self.m[kind.min(1)];
        let mut out = [0i32; 3];
        for a in 0..3 {
            out[a] = if io.bit(&mut m.zero[a], r[a] != 0) {
                let neg = io.bit(&mut self.sign[kind * 9 + a * 3 + normal[a]], r[a] < 0);
                let mag = m.mag[a].code(io, r[a].unsigned_abs().saturating_sub(1))? as i32 + 1;
                if neg {
                    -mag
                } else {
                    mag
                }
            } else {
                0
            };
        }
        Ok(out)
    }
}

/// Weight of a parallelogram across an edge of length `e` (max-norm, grid units): long shared
/// edges (a quad's diagonal) predict better.
fn weight(e: i64) -> i64 {
    1 + e
}

/// Multi-parallelogram predictor over a fully known triangle list (decoded ids).
struct Predictor<'a> {
    tris: &'a [[u32; 3]],
    /// CSR incidence: corners (triangle * 3 + corner) per vertex.
    start: Vec<u32>,
    corners: Vec<u32>,
    /// Half-edges `(u, v, opposite)` sorted.
    halves: Vec<(u32, u32, u32)>,
    /// Per corner (triangle * 3 + k): where the half-edges reversing the edge opposite it start
    /// in `halves`.
    across: Vec<u32>,
}

/// What is known around a vertex: parallelograms (weighted sum, count) and known neighbours
/// (sum, count).
#[derive(Default)]
struct Around {
    sum: [i64; 3],
    n: i64,
    /// Total weight of the parallelograms in `sum`.
    wsum: i64,
    /// Summed normals of the triangles across (twice their areas).
    normal: [i64; 3],
    nsum: [i64; 3],
    nn: i64,
}

impl<'a> Predictor<'a> {
    fn new(tris: &'a [[u32; 3]], nv: usize) -> Self {
        let mut count = vec![0u32; nv + 1];
        for t in tris {
            for &v in t {
                count[v as usize + 1] += 1;
            }
        }
        for i in 0..nv {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut corners = vec![0u32; tris.len() * 3];
        for (i, t) in tris.iter().enumerate() {
            for (k, &v) in t.iter().enumerate() {
                corners[fill[v as usize] as usize] = (i * 3 + k) as u32;
                fill[v as usize] += 1;
            }
        }
        let mut halves: Vec<(u32, u32, u32)> = tris
            .iter()
            .flat_map(|t| (0..3).map(move |k| (t[k], t[(k + 1) % 3], t[(k + 2) % 3])))
            .collect();
        halves.sort_unstable();
        let across = tris
            .iter()
            .flat_map(|t| (0..3).map(move |k| (t[(k + 1) % 3], t[(k + 2) % 3])))
            .map(|(p, q)| halves.partition_point(|h| (h.0, h.1) < (q, p)) as u32)
            .collect();
        Predictor {
            tris,
            start: count,
            corners,
            halves,
            across,
        }
    }

    fn corners_of(&self, v: u32) -> &[u32] {
        &self.corners[self.start[v as usize] as usize..self.start[v as usize + 1] as usize]
    }

    /// Parallelograms and known neighbours of `v`; positions only read where `known`.
    fn around(&self, pos: &[[i32; 3]], known: &[bool], v: u32, with_sums: bool) -> Around {
        let mut r = Around::default();
        for &c in self.corners_of(v) {
            let t = self.tris[(c / 3) as usize];
            let k = (c % 3) as usize;
            let (p, q) = (t[(k + 1) % 3], t[(k + 2) % 3]);
            for w in [p, q] {
                if w != v && known[w as usize] {
                    if with_sums {
                        for (s, &x) in r.nsum.iter_mut().zip(&pos[w as usize]) {
                            *s += x as i64;
                        }
                    }
                    r.nn += 1;
                }
            }
            if p == v || q == v || !known[p as usize] || !known[q as usize] {
                continue;
            }
            let from = self.across[c as usize] as usize;
            for h in &self.halves[from..] {
                if (h.0, h.1) != (q, p) {
                    break;
                }
                let o = h.2;
                if o == v || !known[o as usize] {
                    continue;
                }
                r.n += 1;
                if with_sums {
                    let (pp, pq, po) = (pos[p as usize], pos[q as usize], pos[o as usize]);
                    let e = (0..3)
                        .map(|a| (pp[a] as i64 - pq[a] as i64).abs())
                        .max()
                        .unwrap_or(0);
                    let w = weight(e);
                    for a in 0..3 {
                        r.sum[a] += w * (pp[a] as i64 + pq[a] as i64 - po[a] as i64);
                    }
                    r.wsum += w;
                    let d1 = [0, 1, 2].map(|a| pp[a] as i64 - pq[a] as i64);
                    let d2 = [0, 1, 2].map(|a| po[a] as i64 - pq[a] as i64);
                    for a in 0..3 {
                        let (b, c) = ((a + 1) % 3, (a + 2) % 3);
                        r.normal[a] += d1[b] * d2[c] - d1[c] * d2[b];
                    }
                }
            }
        }
        r
    }

    /// Prediction kind, normal signs and value for vertex `v`; `prev` is the last coded vertex.
    fn predict(
        &self,
        pos: &[[i32; 3]],
        known: &[bool],
        v: u32,
        prev: Option<u32>,
        levels: i32,
    ) -> (usize, [usize; 3], [i32; 3]) {
        let r = self.around(pos, known, v, true);
        let big = r.normal.iter().map(|x| x.abs()).max().unwrap_or(0);
        let normal = r.normal.map(|x| {
            if 3 * x.abs() <= big || big == 0 {
                0
            } else if x > 0 {
                1
            } else {
                2
            }
        });
        let clamp = |x: i64| x.clamp(0, levels as i64) as i32;
        if r.n > 0 {
            let pred = r
                .sum
                .map(|s| clamp((2 * s + r.wsum).div_euclid(2 * r.wsum)));
            return (r.n.min(3) as usize, normal, pred);
        }
        if r.nn > 0 {
            let pred = r.nsum.map(|s| clamp((2 * s + r.nn).div_euclid(2 * r.nn)));
            return (0, [0; 3], pred);
        }
        let pred = match prev {
            Some(p) => pos[p as usize],
            None => [levels / 2; 3],
        };
        (4, [0; 3], pred)
    }

    /// Coding priority of an unknown vertex: parallelograms available, then known neighbours.
    fn priority(&self, pos: &[[i32; 3]], known: &[bool], v: u32) -> (i64, i64) {
        let r = self.around(pos, known, v, false);
        (r.n.min(8), r.nn.min(1))
    }

    /// The vertices whose priority may change when `v` becomes known: its neighbours and the
    /// corners opposite it across its triangles' far edges.
    fn affected(&self, v: u32, out: &mut Vec<u32>) {
        out.clear();
        for &c in self.corners_of(v) {
            let t = self.tris[(c / 3) as usize];
            let k = (c % 3) as usize;
            let (p, q) = (t[(k + 1) % 3], t[(k + 2) % 3]);
            out.push(p);
            out.push(q);
            let from = self.across[c as usize] as usize;
            for h in &self.halves[from..] {
                if (h.0, h.1) != (q, p) {
                    break;
                }
                out.push(h.2);
            }
        }
        out.sort_unstable();
        out.dedup();
    }
}

/// Codes the positions in a greedy order derived from the connectivity alone: next the vertex
/// with the most parallelograms available (then with a known neighbour; ties by lowest id); the
/// lowest unknown id when no vertex has any.
fn code_positions<I: Io>(
    io: &mut I,
    tris: &[[u32; 3]],
    q: &mut [[i32; 3]],
    levels: u32,
    encode: bool,
) -> Result<()> {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    let nv = q.len();
    let pr = Predictor::new(tris, nv);
    let mut models = PosModels::new();
    let lv = levels as i32;
    let mut known = vec![false; nv];
    let mut prio = vec![(-1i64, -1i64); nv];
    let mut heap: BinaryHeap<((i64, i64), Reverse<u32>)> = BinaryHeap::new();
    let mut next_free = 0usize;
    let mut prev: Option<u32> = None;
    let mut touched = Vec::new();
    for _ in 0..nv {
        let v = loop {
            match heap.pop() {
                Some((p, Reverse(v))) if !known[v as usize] && prio[v as usize] == p => break v,
                Some(_) => continue,
                None => {
                    while known[next_free] {
                        next_free += 1;
                    }
                    break next_free as u32;
                }
            }
        };
        let (kind, normal, pred) = pr.predict(q, &known, v, prev, lv);
        let vi = v as usize;
        let want = if encode {
            [0, 1, 2].map(|a| q[vi][a] - pred[a])
        } else {
            [0; 3]
        };
        let r = models.code(io, kind, normal, want)?;
        io.check("position stream")?;
        for a in 0..3 {
            let x = pred[a] as i64 + r[a] as i64;
            if !(0..=lv as i64).contains(&x) {
                return Err(CodecError::corrupt(format!(
                    "mesh vertex {v} coordinate {x} outside 0..={lv}"
                )));
            }
            q[vi][a] = x as i32;
        }
        known[vi] = true;
        prev = Some(v);
        pr.affected(v, &mut touched);
        for &w in &touched {
            if !known[w as usize] {
                let p = pr.priority(q, &known, w);
                if p != prio[w as usize] && p > (0, 0) {
                    prio[w as usize] = p;
                    heap.push((p, Reverse(w)));
                }
            }
        }
    }
    Ok(())
}

/// Encodes a triangle mesh (see the module docs). Errors: no triangles, an index out of range,
/// non-finite positions, `position_bits` outside 1..=16, more than [`MAX_ELEMENTS`] elements.
pub fn encode_mesh(
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
    params: &MeshParams,
) -> Result<MeshEncoding> {
    let nv = positions.len();
    let nt = triangles.len();
    if nt == 0 {
        return Err(CodecError::invalid(format!(
            "mesh has no triangles ({nv} vertices)"
        )));
    }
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
    // Pairing across manifold edges: pair[t * 3 + k] = s * 3 + j.
    let mut edges: HashMap<(u32, u32), Vec<u32>> = HashMap::with_capacity(nt * 2);
    for (i, t) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (u, v) = (t[k], t[(k + 1) % 3]);
            if u != v {
                edges
                    .entry((u.min(v), u.max(v)))
                    .or_default()
                    .push((i * 3 + k) as u32);
            }
        }
    }
    let mut pair = vec![u32::MAX; nt * 3];
    for list in edges.values() {
        if let [a, b] = list[..] {
            let ea = triangles[(a / 3) as usize][(a % 3) as usize];
            let eb = triangles[(b / 3) as usize][(b % 3) as usize];
            if a / 3 != b / 3 && ea != eb {
                pair[a as usize] = b;
                pair[b as usize] = a;
            }
        }
    }
    drop(edges);
    let mut enc = Encoder::new();
    let mut models = ConnModels::new();
    let mut st = Traversal::new(nt);
    let mut vid = vec![u32::MAX; nv];
    let mut vert_order: Vec<u32> = Vec::with_capacity(nv);
    let mut tri_order: Vec<u32> = Vec::with_capacity(nt);
    // Input corner of decoded corner 0, per decoded triangle.
    let mut rot: Vec<u8> = Vec::with_capacity(nt);
    let mut visited = vec![false; nt];
    let mut next_seed = 0usize;
    // Codes input vertex `c` as a symbol with candidate list `list`; returns its decoded id.
    let corner = |models: &mut ConnModels,
                  enc: &mut Encoder,
                  st: &mut Traversal,
                  vid: &mut [u32],
                  order: &mut Vec<u32>,
                  c: u32,
                  list: &[u32],
                  sides: (bool, bool)|
     -> Result<u32> {
        let d = vid[c as usize];
        let s = if d == u32::MAX {
            Sym::New
        } else if let Some(i) = list.iter().position(|&z| z == d) {
            Sym::List(i)
        } else {
            Sym::Explicit(d)
        };
        models.sym(enc, s, sides, list.len(), st.known)?;
        Ok(match s {
            Sym::New => {
                let id = st.new_vertex();
                vid[c as usize] = id;
                order.push(c);
                id
            }
            _ => d,
        })
    };
    while st.tris.len() < nt {
        let (it, r, t) = match st.pop() {
            Some((dt, k)) => {
                let src = tri_order[dt as usize] as usize;
                let ke = (rot[dt as usize] as usize + k as usize) % 3;
                let nb = pair[src * 3 + ke];
                let has = nb != u32::MAX && !visited[(nb / 3) as usize];
                models.neighbour(&mut enc, has);
                let (x, y, w) = st.edge(dt, k);
                if !has {
                    st.boundary.insert((x, y));
                    continue;
                }
                let (n, k2) = ((nb / 3) as usize, (nb % 3) as usize);
                let (list, sides) = st.candidates(x, y, w);
                let c_in = triangles[n][(k2 + 2) % 3];
                let c = corner(
                    &mut models,
                    &mut enc,
                    &mut st,
                    &mut vid,
                    &mut vert_order,
                    c_in,
                    &list,
                    sides,
                )?;
                (n, k2, [y, x, c])
            }
            None => {
                while visited[next_seed] {
                    next_seed += 1;
                }
                let n = next_seed;
                let mut t = [0u32; 3];
                for (k, &c_in) in triangles[n].iter().enumerate() {
                    t[k] = corner(
                        &mut models,
                        &mut enc,
                        &mut st,
                        &mut vid,
                        &mut vert_order,
                        c_in,
                        &[],
                        (false, false),
                    )?;
                }
                (n, 0, t)
            }
        };
        visited[it] = true;
        tri_order.push(it as u32);
        rot.push(r as u8);
        st.add(t);
    }
    let conn = enc.finish();
    for (i, d) in vid.iter_mut().enumerate() {
        if *d == u32::MAX {
            *d = vert_order.len() as u32;
            vert_order.push(i as u32);
        }
    }
    let mut q: Vec<[i32; 3]> = vert_order
        .iter()
        .map(|&o| quant.quantize(&positions[o as usize]))
        .collect();
    let mut enc = Encoder::new();
    code_positions(&mut enc, &st.tris, &mut q, quant.levels, true)?;
    let pbytes = enc.finish();
    let mut out = Vec::with_capacity(HEADER + conn.len() + pbytes.len());
    out.push(VERSION);
    out.push(params.position_bits);
    out.extend_from_slice(&(nv as u32).to_le_bytes());
    out.extend_from_slice(&(nt as u32).to_le_bytes());
    for v in quant.min.iter().chain(quant.max.iter()) {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&(conn.len() as u32).to_le_bytes());
    out.extend_from_slice(&conn);
    out.extend_from_slice(&pbytes);
    let mesh = DecodedMesh {
        positions: q.iter().map(|p| quant.dequantize(p)).collect(),
        triangles: st.tris,
    };
    Ok(MeshEncoding {
        bytes: out,
        mesh,
        vertex_order: vert_order,
        triangle_order: tri_order,
    })
}

struct Cursor<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8]> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.b.len())
            .ok_or_else(|| {
                CodecError::truncated(
                    format!("mesh {what}"),
                    (self.pos as u64).saturating_add(n as u64),
                    self.b.len() as u64,
                )
            })?;
        let s = &self.b[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn u32(&mut self, what: &str) -> Result<u32> {
        let s = self.take(4, what)?;
        Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }
}

/// Peak bytes the mesh decoder (and a caller's geometry built from its output) may hold per
/// declared triangle and per declared vertex: the traversal's triangles, half-edge map, per-vertex
/// edge lists and stack, the quantised and decoded positions (measured on real meshes, with
/// headroom: `tests/mesh.rs`).
pub const DECODE_BYTES_PER_TRIANGLE: u64 = 192;
/// See [`DECODE_BYTES_PER_TRIANGLE`].
pub const DECODE_BYTES_PER_VERTEX: u64 = 192;

/// Estimated peak bytes of decoding a mesh of `nv` vertices and `nt` triangles.
pub fn decode_estimate(nv: u64, nt: u64) -> u64 {
    nv.saturating_mul(DECODE_BYTES_PER_VERTEX)
        .saturating_add(nt.saturating_mul(DECODE_BYTES_PER_TRIANGLE))
}

/// Decodes a mesh with the default [`Limits`] ([`decode_mesh_with`]).
pub fn decode_mesh(data: &[u8]) -> Result<DecodedMesh> {
    decode_mesh_with(data, &mut Limits::default())
}

/// Decodes a mesh. Declared counts are checked against what the stream's length can hold before
/// allocating (see `docs/FORMAT.md`), then their estimated memory ([`decode_estimate`]) is taken
/// out of `limits`; every reference is checked against the vertices known so far. Never panics.
pub fn decode_mesh_with(data: &[u8], limits: &mut Limits) -> Result<DecodedMesh> {
    let mut c = Cursor { b: data, pos: 0 };
    let h = c.take(2, "header")?;
    if h[0] != VERSION {
        return Err(CodecError::corrupt(format!(
            "mesh stream version {} (expected {VERSION})",
            h[0]
        )));
    }
    let bits = h[1];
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
    if nt == 0 {
        return Err(CodecError::corrupt("mesh declares no triangles"));
    }
    let mut bb = [0f32; 6];
    for v in bb.iter_mut() {
        *v = f32::from_bits(c.u32("bounding box")?);
    }
    let (min, max) = ([bb[0], bb[1], bb[2]], [bb[3], bb[4], bb[5]]);
    if bb.iter().any(|v| !v.is_finite()) || (0..3).any(|a| min[a] > max[a]) {
        return Err(CodecError::corrupt("mesh bounding box"));
    }
    let clen = c.u32("connectivity length")? as usize;
    let conn = c.take(clen, "connectivity bytes")?;
    let pbytes = &data[c.pos..];
    if nt > PER_BYTE * conn.len() {
        return Err(CodecError::limits(format!(
            "mesh declares {nt} triangles; {} connectivity bytes hold at most {}",
            conn.len(),
            PER_BYTE * conn.len()
        )));
    }
    if nv > PER_BYTE * pbytes.len() {
        return Err(CodecError::limits(format!(
            "mesh declares {nv} vertices; {} position bytes hold at most {}",
            pbytes.len(),
            PER_BYTE * pbytes.len()
        )));
    }
    limits.reserve(
        format!("mesh stream of {nv} vertices and {nt} triangles"),
        decode_estimate(nv as u64, nt as u64),
    )?;
    let mut io = Dec {
        d: Decoder::new(conn),
        len: conn.len(),
    };
    let mut models = ConnModels::new();
    // Grown as triangles actually decode; the reservation is what a real mesh of this length holds.
    let mut st = Traversal::new(nt.min(8 * conn.len()));
    let corner = |models: &mut ConnModels,
                  io: &mut Dec,
                  st: &mut Traversal,
                  list: &[u32],
                  sides: (bool, bool)|
     -> Result<u32> {
        let s = models.sym(io, Sym::New, sides, list.len(), st.known)?;
        io.check("connectivity stream")?;
        Ok(match s {
            Sym::New => {
                if st.known as usize >= nv {
                    return Err(CodecError::corrupt(format!(
                        "mesh connectivity uses more than the declared {nv} vertices"
                    )));
                }
                st.new_vertex()
            }
            Sym::List(i) => list[i],
            Sym::Explicit(d) => d,
        })
    };
    while st.tris.len() < nt {
        let t = match st.pop() {
            Some((dt, k)) => {
                let has = models.neighbour(&mut io, false);
                io.check("connectivity stream")?;
                let (x, y, w) = st.edge(dt, k);
                if !has {
                    st.boundary.insert((x, y));
                    continue;
                }
                let (list, sides) = st.candidates(x, y, w);
                let c = corner(&mut models, &mut io, &mut st, &list, sides)?;
                [y, x, c]
            }
            None => {
                let mut t = [0u32; 3];
                for v in t.iter_mut() {
                    *v = corner(&mut models, &mut io, &mut st, &[], (false, false))?;
                }
                t
            }
        };
        st.add(t);
    }
    if !io.d.exact_end() {
        return Err(CodecError::corrupt("mesh connectivity stream length"));
    }
    let mut q = vec![[0i32; 3]; nv];
    let mut io = Dec {
        d: Decoder::new(pbytes),
        len: pbytes.len(),
    };
    let levels = (1u32 << bits) - 1;
    code_positions(&mut io, &st.tris, &mut q, levels, false)?;
    if !io.d.exact_end() {
        return Err(CodecError::corrupt("mesh position stream length"));
    }
    let quant = Quant { min, max, levels };
    Ok(DecodedMesh {
        positions: q.iter().map(|p| quant.dequantize(p)).collect(),
        triangles: st.tris,
    })
}
