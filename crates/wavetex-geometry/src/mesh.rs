//! Triangle meshes: OBJ (via `tobj`) and PLY (ASCII and binary, via `ply-rs-bw`) loading, fan
//! triangulation, cleaning (degenerate triangles dropped and counted), smooth vertex normals and
//! edge adjacency.
//!
//! Loading reads only regular files (a FIFO, a device such as `/dev/zero` or a folder is refused
//! before anything is read) of at most [`MeshLoadParams::max_file_bytes`], and refuses a polygon
//! of more than [`MeshLoadParams::max_face_vertices`] corners (a fan of 200,000 slivers around one
//! vertex is not a surface anyone scanned, and it would cost the rasterizer minutes).

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek};
use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};

use crate::error::GeometryError;

/// Largest number of vertices or faces accepted from a file.
pub const MAX_ELEMENTS: usize = 50_000_000;

/// Default of [`MeshLoadParams::max_file_bytes`]: 2 GiB.
pub const DEFAULT_MAX_MESH_BYTES: u64 = 2 << 30;

/// Default of [`MeshLoadParams::max_face_vertices`].
pub const DEFAULT_MAX_FACE_VERTICES: usize = 1024;

/// Limits of [`Mesh::load_with`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MeshLoadParams {
    /// Largest mesh file read, in bytes.
    pub max_file_bytes: u64,
    /// Most corners of one polygon (it is split into `corners - 2` triangles).
    pub max_face_vertices: usize,
}

impl Default for MeshLoadParams {
    fn default() -> Self {
        MeshLoadParams {
            max_file_bytes: DEFAULT_MAX_MESH_BYTES,
            max_face_vertices: DEFAULT_MAX_FACE_VERTICES,
        }
    }
}

/// Why a file was not opened by [`open_regular`].
#[derive(Debug)]
pub enum OpenError {
    /// The OS refused (missing file, permissions, ...).
    Io(std::io::Error),
    /// The path is not a regular file; the kind of thing it is.
    NotRegular(&'static str),
    /// The file is larger than the cap.
    TooLarge {
        /// Its length.
        bytes: u64,
        /// The cap.
        cap: u64,
    },
}

impl std::fmt::Display for OpenError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            OpenError::Io(e) => write!(f, "{e}"),
            OpenError::NotRegular(what) => write!(f, "not a regular file ({what})"),
            OpenError::TooLarge { bytes, cap } => {
                write!(f, "file is {bytes} bytes, over the cap of {cap} bytes")
            }
        }
    }
}

fn file_kind(m: &std::fs::Metadata) -> &'static str {
    let t = m.file_type();
    if t.is_dir() {
        return "a folder";
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return "a FIFO";
        }
        if t.is_char_device() {
            return "a character device";
        }
        if t.is_block_device() {
            return "a block device";
        }
        if t.is_socket() {
            return "a socket";
        }
    }
    "not a plain file"
}

/// Opens `path` for reading if it is a regular file (symlinks followed) of at most `cap` bytes.
/// The type is checked before opening (opening a FIFO would block) and again on the open handle.
pub fn open_regular(path: &Path, cap: u64) -> Result<File, OpenError> {
    let check = |m: &std::fs::Metadata| -> Result<(), OpenError> {
        if !m.is_file() {
            return Err(OpenError::NotRegular(file_kind(m)));
        }
        if m.len() > cap {
            return Err(OpenError::TooLarge {
                bytes: m.len(),
                cap,
            });
        }
        Ok(())
    };
    check(&std::fs::metadata(path).map_err(OpenError::Io)?)?;
    let f = File::open(path).map_err(OpenError::Io)?;
    check(&f.metadata().map_err(OpenError::Io)?)?;
    Ok(f)
}

fn open_mesh_file(path: &Path, cap: u64) -> Result<File, GeometryError> {
    open_regular(path, cap).map_err(|e| match e {
        OpenError::Io(cause) => GeometryError::Io {
            path: path.to_path_buf(),
            cause,
        },
        OpenError::NotRegular(_) => GeometryError::Io {
            path: path.to_path_buf(),
            cause: std::io::Error::new(std::io::ErrorKind::InvalidInput, e.to_string()),
        },
        OpenError::TooLarge { .. } => GeometryError::Limit {
            path: path.to_path_buf(),
            message: e.to_string(),
        },
    })
}

/// A cleaned triangle mesh in world (object) coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    /// Vertex positions.
    pub positions: Vec<Point3<f64>>,
    /// Triangles as vertex indices (all valid and non-degenerate).
    pub triangles: Vec<[u32; 3]>,
    /// Smooth per-vertex normals: area-weighted sum of face normals, unit length (`+z` for
    /// vertices used by no triangle).
    pub normals: Vec<Vector3<f64>>,
    /// How many input triangles were dropped as degenerate (repeated index or zero area).
    pub dropped_degenerate: usize,
}

fn mem_path() -> PathBuf {
    PathBuf::from("<in-memory mesh>")
}

impl Mesh {
    /// Loads an OBJ or PLY file (chosen by extension) with the default [`MeshLoadParams`].
    /// Polygons are triangulated as fans.
    pub fn load(path: &Path) -> Result<Mesh, GeometryError> {
        Self::load_with(path, &MeshLoadParams::default())
    }

    /// Loads an OBJ or PLY file (chosen by extension) within `limits`. Polygons are triangulated
    /// as fans (linear in their corner count).
    pub fn load_with(path: &Path, limits: &MeshLoadParams) -> Result<Mesh, GeometryError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .unwrap_or_default();
        let (positions, polygons) = match ext.as_str() {
            "obj" => read_obj(path, limits.max_file_bytes)?,
            "ply" => read_ply(path, limits.max_file_bytes)?,
            _ => {
                return Err(GeometryError::Unsupported {
                    path: path.to_path_buf(),
                    extension: ext,
                })
            }
        };
        let mut triangles = Vec::new();
        for (f, poly) in polygons.iter().enumerate() {
            if poly.len() < 3 {
                return Err(GeometryError::InvalidMesh {
                    path: path.to_path_buf(),
                    message: format!("face {f} has {} vertices (at least 3 needed)", poly.len()),
                });
            }
            if poly.len() > limits.max_face_vertices {
                return Err(GeometryError::Limit {
                    path: path.to_path_buf(),
                    message: format!(
                        "face {f} has {} vertices, over the limit of {} per face",
                        poly.len(),
                        limits.max_face_vertices
                    ),
                });
            }
            for k in 1..poly.len() - 1 {
                triangles.push([poly[0], poly[k], poly[k + 1]]);
            }
        }
        Self::clean(path.to_path_buf(), positions, triangles)
    }

    /// Builds a mesh from positions and triangles with the same cleaning as [`Mesh::load`].
    pub fn from_triangles(
        positions: Vec<Point3<f64>>,
        triangles: Vec<[u32; 3]>,
    ) -> Result<Mesh, GeometryError> {
        Self::clean(mem_path(), positions, triangles)
    }

    fn clean(
        path: PathBuf,
        positions: Vec<Point3<f64>>,
        triangles: Vec<[u32; 3]>,
    ) -> Result<Mesh, GeometryError> {
        if positions.len() > u32::MAX as usize {
            return Err(GeometryError::Limit {
                path,
                message: format!("{} vertices", positions.len()),
            });
        }
        for (i, p) in positions.iter().enumerate() {
            if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
                return Err(GeometryError::InvalidMesh {
                    path,
                    message: format!("vertex {i} has a non-finite position"),
                });
            }
        }
        let n = positions.len();
        let mut kept = Vec::with_capacity(triangles.len());
        let mut dropped = 0usize;
        for (t, tri) in triangles.iter().enumerate() {
            if let Some(&bad) = tri.iter().find(|&&v| v as usize >= n) {
                return Err(GeometryError::InvalidMesh {
                    path,
                    message: format!("triangle {t} references vertex {bad} but there are {n}"),
                });
            }
            let [a, b, c] = *tri;
            if a == b || b == c || a == c {
                dropped += 1;
                continue;
            }
            let (pa, pb, pc) = (
                positions[a as usize],
                positions[b as usize],
                positions[c as usize],
            );
            let cross = (pb - pa).cross(&(pc - pa)).norm();
            let scale = (pb - pa)
                .norm_squared()
                .max((pc - pa).norm_squared())
                .max((pc - pb).norm_squared());
            if cross.is_nan() || cross <= 1e-12 * scale {
                dropped += 1;
                continue;
            }
            kept.push(*tri);
        }
        if kept.is_empty() {
            return Err(GeometryError::InvalidMesh {
                path,
                message: format!(
                    "no valid triangle ({} given, {dropped} degenerate)",
                    triangles.len()
                ),
            });
        }
        let mut normals = vec![Vector3::zeros(); n];
        for tri in &kept {
            let [a, b, c] = tri.map(|v| v as usize);
            let w = (positions[b] - positions[a]).cross(&(positions[c] - positions[a]));
            normals[a] += w;
            normals[b] += w;
            normals[c] += w;
        }
        for nrm in &mut normals {
            let len = nrm.norm();
            *nrm = if len > 0.0 && len.is_finite() {
                *nrm / len
            } else {
                Vector3::z()
            };
        }
        Ok(Mesh {
            positions,
            triangles: kept,
            normals,
            dropped_degenerate: dropped,
        })
    }

    /// Vertex positions of triangle `t`.
    pub fn triangle_points(&self, t: usize) -> [Point3<f64>; 3] {
        self.triangles[t].map(|v| self.positions[v as usize])
    }

    /// Unit face normal of triangle `t` (counter-clockwise winding, right-hand rule).
    pub fn face_normal(&self, t: usize) -> Vector3<f64> {
        let [a, b, c] = self.triangle_points(t);
        (b - a).cross(&(c - a)).normalize()
    }

    /// Area of triangle `t`.
    pub fn triangle_area(&self, t: usize) -> f64 {
        let [a, b, c] = self.triangle_points(t);
        0.5 * (b - a).cross(&(c - a)).norm()
    }

    /// Point of triangle `t` at barycentrics `b` (weights of its vertices 0, 1, 2).
    pub fn point_at(&self, t: usize, b: [f64; 3]) -> Point3<f64> {
        let [p0, p1, p2] = self.triangle_points(t);
        Point3::from(p0.coords * b[0] + p1.coords * b[1] + p2.coords * b[2])
    }

    /// Interpolated smooth normal (unit) of triangle `t` at barycentrics `b`.
    pub fn normal_at(&self, t: usize, b: [f64; 3]) -> Vector3<f64> {
        let [a, bb, c] = self.triangles[t].map(|v| self.normals[v as usize]);
        let n = a * b[0] + bb * b[1] + c * b[2];
        let len = n.norm();
        if len > 1e-12 {
            n / len
        } else {
            self.face_normal(t)
        }
    }

    /// For each triangle, the triangle across each edge (`u32::MAX` for none). Edge `k` is the
    /// edge opposite vertex `k`, i.e. from vertex `(k + 1) % 3` to vertex `(k + 2) % 3`.
    /// Edges shared by more than two triangles (non-manifold) count as having no neighbour.
    pub fn triangle_neighbors(&self) -> Vec<[u32; 3]> {
        let mut edges: HashMap<(u32, u32), Vec<(u32, u8)>> = HashMap::new();
        for (t, tri) in self.triangles.iter().enumerate() {
            for k in 0..3 {
                let a = tri[(k + 1) % 3];
                let b = tri[(k + 2) % 3];
                edges
                    .entry((a.min(b), a.max(b)))
                    .or_default()
                    .push((t as u32, k as u8));
            }
        }
        let mut out = vec![[u32::MAX; 3]; self.triangles.len()];
        for list in edges.values() {
            if let [(t0, k0), (t1, k1)] = list[..] {
                out[t0 as usize][k0 as usize] = t1;
                out[t1 as usize][k1 as usize] = t0;
            }
        }
        out
    }

    /// Whether the mesh is closed and oriented outward: with vertices at the same position taken
    /// as one (seams of a texture layout split them), every directed edge is used once and its
    /// reverse once, and the enclosed signed volume is positive. Then, seen from outside, the
    /// nearest surface along any ray faces the viewer, so back faces can be skipped
    /// ([`crate::RasterParams::cull_back_faces`]).
    pub fn is_closed_outward(&self) -> bool {
        if self.triangles.is_empty() {
            return false;
        }
        let mut weld: HashMap<[u64; 3], u32> = HashMap::with_capacity(self.positions.len());
        let ids: Vec<u32> = self
            .positions
            .iter()
            .enumerate()
            .map(|(i, p)| {
                // +0.0 and -0.0 are one position.
                let key = [p.x, p.y, p.z].map(|c| (c + 0.0).to_bits());
                *weld.entry(key).or_insert(i as u32)
            })
            .collect();
        let mut edges: HashMap<(u32, u32), u32> = HashMap::with_capacity(self.triangles.len() * 3);
        for tri in &self.triangles {
            let t = tri.map(|v| ids[v as usize]);
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                if a == b {
                    return false;
                }
                *edges.entry((a, b)).or_insert(0) += 1;
            }
        }
        let paired = edges
            .iter()
            .all(|(&(a, b), &c)| c == 1 && edges.get(&(b, a)) == Some(&1));
        if !paired {
            return false;
        }
        let volume: f64 = self
            .triangles
            .iter()
            .map(|tri| {
                let [a, b, c] = tri.map(|v| self.positions[v as usize].coords);
                a.dot(&b.cross(&c))
            })
            .sum();
        volume > 0.0
    }

    /// A sphere containing all vertices used by triangles: `(centre, radius)` with the centre at
    /// the bounding box centre.
    pub fn bounding_sphere(&self) -> (Point3<f64>, f64) {
        // Each used vertex once (minimum, maximum and the largest distance do not depend on
        // the order or on repeats, so this is the same sphere as visiting every corner, with a
        // sixth of the work: renders ask for it several times per frame).
        let mut used = vec![false; self.positions.len()];
        for tri in &self.triangles {
            for &v in tri {
                used[v as usize] = true;
            }
        }
        let used = || {
            self.positions
                .iter()
                .zip(&used)
                .filter(|(_, &u)| u)
                .map(|(p, _)| p)
        };
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for p in used() {
            lo = lo.inf(&p.coords);
            hi = hi.sup(&p.coords);
        }
        let c = Point3::from((lo + hi) * 0.5);
        let mut r: f64 = 0.0;
        for p in used() {
            r = r.max((p - c).norm());
        }
        (c, r)
    }
}

type RawMesh = (Vec<Point3<f64>>, Vec<Vec<u32>>);

fn read_obj(path: &Path, cap: u64) -> Result<RawMesh, GeometryError> {
    let file = open_mesh_file(path, cap)?;
    let mut reader = BufReader::new(file);
    let opts = tobj::LoadOptions {
        single_index: false,
        triangulate: false,
        ignore_points: true,
        ignore_lines: true,
    };
    // tobj 4.0.5 multiplies texture-coordinate and normal indices without checking for overflow
    // (`vt * 2 + 1`, `vn * 3 + 2`), which panics where overflow checks are on (found by fuzzing: tests
    // `mesh_io::fuzz_regression_inputs`); the parser is caught so that such a file is an error.
    let parsed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        tobj::load_obj_buf(&mut reader, &opts, |_| Err(tobj::LoadError::OpenFileFailed))
    }))
    .map_err(|_| GeometryError::Decode {
        path: path.to_path_buf(),
        message: "OBJ: the parser failed on an out-of-range index".into(),
    })?;
    let (models, _materials) = parsed.map_err(|e| GeometryError::Decode {
        path: path.to_path_buf(),
        message: format!("OBJ: {e}"),
    })?;
    let mut positions = Vec::new();
    let mut polygons = Vec::new();
    for model in &models {
        let m = &model.mesh;
        let base = positions.len() as u64;
        if m.positions.len() % 3 != 0 {
            return Err(GeometryError::Decode {
                path: path.to_path_buf(),
                message: format!(
                    "OBJ object {:?}: position count not a multiple of 3",
                    model.name
                ),
            });
        }
        for p in m.positions.chunks_exact(3) {
            positions.push(Point3::new(p[0] as f64, p[1] as f64, p[2] as f64));
        }
        if positions.len() > MAX_ELEMENTS {
            return Err(GeometryError::Limit {
                path: path.to_path_buf(),
                message: format!("more than {MAX_ELEMENTS} vertices"),
            });
        }
        let remap = |i: u32| -> Result<u32, GeometryError> {
            u32::try_from(base + i as u64).map_err(|_| GeometryError::Limit {
                path: path.to_path_buf(),
                message: "vertex index overflows u32".into(),
            })
        };
        if m.face_arities.is_empty() {
            if m.indices.len() % 3 != 0 {
                return Err(GeometryError::Decode {
                    path: path.to_path_buf(),
                    message: "triangle index count not a multiple of 3".into(),
                });
            }
            for f in m.indices.chunks_exact(3) {
                polygons.push(vec![remap(f[0])?, remap(f[1])?, remap(f[2])?]);
            }
        } else {
            let mut at = 0usize;
            for &arity in &m.face_arities {
                let end = at + arity as usize;
                let Some(face) = m.indices.get(at..end) else {
                    return Err(GeometryError::Decode {
                        path: path.to_path_buf(),
                        message: "face arities exceed the index list".into(),
                    });
                };
                polygons.push(face.iter().map(|&i| remap(i)).collect::<Result<_, _>>()?);
                at = end;
            }
        }
    }
    Ok((positions, polygons))
}

fn prop_f64(p: &ply_rs_bw::ply::Property) -> Option<f64> {
    use ply_rs_bw::ply::Property as P;
    Some(match *p {
        P::Char(v) => v as f64,
        P::UChar(v) => v as f64,
        P::Short(v) => v as f64,
        P::UShort(v) => v as f64,
        P::Int(v) => v as f64,
        P::UInt(v) => v as f64,
        P::Float(v) => v as f64,
        P::Double(v) => v,
        _ => return None,
    })
}

fn prop_index_list(p: &ply_rs_bw::ply::Property) -> Option<Vec<i64>> {
    use ply_rs_bw::ply::Property as P;
    Some(match p {
        P::ListChar(v) => v.iter().map(|&x| x as i64).collect(),
        P::ListUChar(v) => v.iter().map(|&x| x as i64).collect(),
        P::ListShort(v) => v.iter().map(|&x| x as i64).collect(),
        P::ListUShort(v) => v.iter().map(|&x| x as i64).collect(),
        P::ListInt(v) => v.iter().map(|&x| x as i64).collect(),
        P::ListUInt(v) => v.iter().map(|&x| x as i64).collect(),
        _ => return None,
    })
}

fn read_ply(path: &Path, cap: u64) -> Result<RawMesh, GeometryError> {
    use ply_rs_bw::parser::Parser;
    use ply_rs_bw::ply::{DefaultElement, Encoding};
    let io = |cause| GeometryError::Io {
        path: path.to_path_buf(),
        cause,
    };
    let dec = |message: String| GeometryError::Decode {
        path: path.to_path_buf(),
        message,
    };
    let file = open_mesh_file(path, cap)?;
    let file_len = file.metadata().map_err(io)?.len();
    let mut reader = BufReader::new(file);
    let parser = Parser::<DefaultElement>::new();
    // Check the header's element counts against the file size before the payload is allocated.
    let header = parser
        .read_ply_header(&mut reader)
        .map_err(|e| dec(format!("PLY header: {e}")))?;
    let min_bytes_per_element: u64 = match header.encoding {
        Encoding::Ascii => 2,
        _ => 1,
    };
    let mut total: u64 = 0;
    for (name, el) in header.elements.iter() {
        if el.count > MAX_ELEMENTS {
            return Err(GeometryError::Limit {
                path: path.to_path_buf(),
                message: format!("element {name:?} has {} entries", el.count),
            });
        }
        total += el.count as u64 * min_bytes_per_element * el.properties.len().max(1) as u64;
    }
    if total > file_len {
        return Err(dec(format!(
            "PLY header declares more elements than the {file_len}-byte file can hold"
        )));
    }
    reader.rewind().map_err(io)?;
    let mut all = Vec::new();
    reader.read_to_end(&mut all).map_err(io)?;
    let ply = parser
        .read_ply(&mut all.as_slice())
        .map_err(|e| dec(format!("PLY: {e}")))?;
    let verts = ply
        .payload
        .get("vertex")
        .ok_or_else(|| dec("PLY has no `vertex` element".into()))?;
    let mut positions = Vec::with_capacity(verts.len());
    for (i, v) in verts.iter().enumerate() {
        let mut xyz = [0.0; 3];
        for (k, name) in ["x", "y", "z"].iter().enumerate() {
            xyz[k] = v
                .get(*name)
                .and_then(prop_f64)
                .ok_or_else(|| dec(format!("vertex {i}: missing or non-scalar `{name}`")))?;
        }
        positions.push(Point3::new(xyz[0], xyz[1], xyz[2]));
    }
    let faces = ply
        .payload
        .get("face")
        .ok_or_else(|| dec("PLY has no `face` element".into()))?;
    let mut polygons = Vec::with_capacity(faces.len());
    for (f, face) in faces.iter().enumerate() {
        let list = face
            .get("vertex_indices")
            .or_else(|| face.get("vertex_index"))
            .and_then(prop_index_list)
            .ok_or_else(|| dec(format!("face {f}: missing `vertex_indices` list")))?;
        let mut poly = Vec::with_capacity(list.len());
        for &i in &list {
            let idx = u32::try_from(i).map_err(|_| GeometryError::InvalidMesh {
                path: path.to_path_buf(),
                message: format!("face {f} has vertex index {i}"),
            })?;
            poly.push(idx);
        }
        polygons.push(poly);
    }
    Ok((positions, polygons))
}
