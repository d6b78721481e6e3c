//! Shadow maps: is a surface point lit by a light?
//!
//! [`ShadowMap::build`] rasterizes the mesh's depth from the light with the same watertight
//! rasterizer as the views: a perspective map from a point light aimed at the mesh's bounding
//! sphere (field of view just covering it, at most 150 degrees), or an orthographic map along a
//! directional light. [`ShadowMap::lit`] compares a point's light-space depth with the map at the
//! nearest texel using a slope-scaled bias (one texel's footprint times `1 + bias_slope * tan θ`).
//! [`ShadowMap::lit_points`] gives the same answers for a set of points without the whole map:
//! the same scan at the samples their tests read alone.

use nalgebra::{Point3, Vector3};

use crate::camera::Camera;
use crate::fastmath::floor;
use crate::light::Light;
use crate::mesh::Mesh;
use crate::raster::{prepared, scan_depth, scan_depth_at, ChosenSamples, RasterParams, ScreenTri};

/// Parameters of [`ShadowMap::build`].
#[derive(Debug, Clone, PartialEq)]
pub struct ShadowParams {
    /// Map resolution (square), default 1024.
    pub resolution: u32,
    /// Constant bias in texel footprints, default 1.0.
    pub bias_constant: f64,
    /// Slope bias factor (multiplies `tan θ`, clamped at 10), default 1.5.
    pub bias_slope: f64,
    /// Draw only the triangles that face the light ([`RasterParams::cull_back_faces`]): the
    /// same map for a closed, outward-oriented mesh lit from outside it, about half the work.
    /// Default off.
    pub cull_back_faces: bool,
}

impl Default for ShadowParams {
    fn default() -> Self {
        ShadowParams {
            resolution: 1024,
            bias_constant: 1.0,
            bias_slope: 1.5,
            cull_back_faces: false,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Projection {
    Perspective(Camera),
    Orthographic {
        origin: Point3<f64>,
        ax: Vector3<f64>,
        ay: Vector3<f64>,
        az: Vector3<f64>,
        scale: f64,
        c: f64,
    },
}

/// Depth map of a mesh seen from a light.
#[derive(Debug, Clone, PartialEq)]
pub struct ShadowMap {
    light: Light,
    res: u32,
    depth: Vec<f32>,
    proj: Projection,
    params: ShadowParams,
}

/// What [`ShadowMap::lit`] needs of a point besides the map.
enum Query {
    /// Decided without the map.
    Known(bool),
    /// Lit when `threshold` (the point's light-space depth less the bias) is at most the map's
    /// depth at `(x, y)`.
    Sample { x: u32, y: u32, threshold: f64 },
}

/// A map's projection and its triangles in map coordinates, before scanning.
struct Frame {
    proj: Projection,
    tris: Vec<ScreenTri>,
    perspective: bool,
}

impl ShadowMap {
    /// Builds the map for `mesh` lit by `light`.
    pub fn build(mesh: &Mesh, light: &Light, params: &ShadowParams) -> ShadowMap {
        let res = params.resolution.max(1);
        let frame = frame(mesh, light, params, res);
        let depth = scan_depth(&frame.tris, res, res, 1, frame.perspective);
        ShadowMap {
            light: *light,
            res,
            depth,
            proj: frame.proj,
            params: params.clone(),
        }
    }

    /// [`ShadowMap::lit`] of each point `points[i]` with normal `normals[i]` (`false` where
    /// `only` is given and `only[i]` is not `true`), without building the whole map: the map's
    /// depth is computed at the samples these tests read alone, by the same scan, so every
    /// answer is the one [`ShadowMap::build`] then [`ShadowMap::lit`] gives. A point's test
    /// reads one sample; a map of 1024 squared has a million, of which the visible texels of a
    /// view read a few percent.
    pub fn lit_points(
        mesh: &Mesh,
        light: &Light,
        params: &ShadowParams,
        points: &[Point3<f64>],
        normals: &[Vector3<f64>],
        only: Option<&[bool]>,
    ) -> Vec<bool> {
        let res = params.resolution.max(1);
        let frame = frame(mesh, light, params, res);
        let queries: Vec<Query> = points
            .iter()
            .zip(normals)
            .enumerate()
            .map(|(i, (p, n))| match only {
                Some(f) if f.get(i) != Some(&true) => Query::Known(false),
                _ => query(light, &frame.proj, params, res, p, n),
            })
            .collect();
        let pairs: Vec<(u32, u32)> = queries
            .iter()
            .filter_map(|q| match *q {
                Query::Sample { x, y, .. } => Some((x, y)),
                Query::Known(_) => None,
            })
            .collect();
        let (chosen, index) = ChosenSamples::new(res, res, &pairs);
        let depth = scan_depth_at(&frame.tris, res, res, frame.perspective, &chosen);
        let mut at = index.iter();
        queries
            .iter()
            .map(|q| match *q {
                Query::Known(lit) => lit,
                Query::Sample { threshold, .. } => {
                    let k = at.next().copied().unwrap_or(usize::MAX);
                    depth.get(k).is_some_and(|&d| threshold <= f64::from(d))
                }
            })
            .collect()
    }

    /// Most bytes [`ShadowMap::lit_points`] holds for a map of `resolution` squared, `points`
    /// points and a mesh of `triangles` triangles: the chosen samples (a bit per map sample,
    /// and a 4-byte count per 64 of them), per point its query, sample index, depth and answer,
    /// and the triangles in map coordinates. (A whole map, [`ShadowMap::build`], holds 4 bytes
    /// per sample.)
    pub fn lit_points_bytes(resolution: u32, points: usize, triangles: usize) -> u64 {
        let r = u64::from(resolution.max(1));
        let per_point = std::mem::size_of::<Query>()
            + std::mem::size_of::<(u32, u32)>()
            + std::mem::size_of::<usize>()
            + std::mem::size_of::<f32>()
            + std::mem::size_of::<bool>();
        let words = r.div_ceil(64) * r;
        (words * 12)
            .saturating_add((points as u64).saturating_mul(per_point as u64))
            .saturating_add(
                (triangles as u64).saturating_mul(std::mem::size_of::<ScreenTri>() as u64),
            )
    }

    /// Map resolution.
    pub fn resolution(&self) -> u32 {
        self.res
    }

    /// Whether `p` (surface normal `n`) receives light: `false` when the surface faces away from
    /// the light or something nearer to the light covers it; `true` outside the map.
    pub fn lit(&self, p: &Point3<f64>, n: &Vector3<f64>) -> bool {
        match query(&self.light, &self.proj, &self.params, self.res, p, n) {
            Query::Known(lit) => lit,
            Query::Sample { x, y, threshold } => {
                let d = self.depth[y as usize * self.res as usize + x as usize];
                threshold <= f64::from(d)
            }
        }
    }
}

/// The map's projection and triangles for `mesh` lit by `light` (module doc).
fn frame(mesh: &Mesh, light: &Light, params: &ShadowParams, res: u32) -> Frame {
    let (center, r) = mesh.bounding_sphere();
    let r = r.max(1e-12);
    match *light {
        Light::Point { position, .. } => {
            let d = (position - center).norm();
            let half = if d > r {
                (r / d).asin() * 1.02
            } else {
                75f64.to_radians()
            };
            let half = half.min(75f64.to_radians());
            let f = 0.5 * res as f64 / half.tan();
            let target = if d > 1e-12 * r {
                center
            } else {
                center + Vector3::z() * r
            };
            let cam = Camera::look_at(res, res, f, position, target, Vector3::y());
            let (_, tris) = prepared(
                mesh,
                &cam,
                &RasterParams {
                    samples_per_axis: 1,
                    near: 1e-6 * r,
                    cull_back_faces: params.cull_back_faces,
                },
            );
            Frame {
                proj: Projection::Perspective(cam),
                tris,
                perspective: true,
            }
        }
        Light::Directional { direction, .. } => {
            let az = -direction.into_inner();
            let helper = if az.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            let ax = helper.cross(&az).normalize();
            let ay = az.cross(&ax);
            let origin = center - az * (2.0 * r);
            let scale = 0.5 * res as f64 / (r * 1.02);
            let c = (res as f64 - 1.0) * 0.5;
            let proj = Projection::Orthographic {
                origin,
                ax,
                ay,
                az,
                scale,
                c,
            };
            let tris: Vec<ScreenTri> = mesh
                .triangles
                .iter()
                .enumerate()
                .filter_map(|(t, tri)| {
                    let p = tri.map(|v| mesh.positions[v as usize]);
                    // Depth grows along `az`: a triangle faces the light when its normal
                    // points against it.
                    let front = (p[1] - p[0]).cross(&(p[2] - p[0])).dot(&az) < 0.0;
                    if params.cull_back_faces && !front {
                        return None;
                    }
                    let q = p.map(|v| ortho(&proj, &v));
                    Some(ScreenTri {
                        p: q.map(|(x, y, _)| [x, y]),
                        z: q.map(|(_, _, z)| z),
                        attr: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
                        id: t as u32,
                        front,
                    })
                })
                .collect();
            Frame {
                proj,
                tris,
                perspective: false,
            }
        }
    }
}

/// Light-space `(x, y, depth, texel footprint)` of a world point.
fn light_space(proj: &Projection, p: &Point3<f64>) -> Option<(f64, f64, f64, f64)> {
    match proj {
        Projection::Perspective(cam) => {
            let (u, v, z) = cam.project(p)?;
            Some((u, v, z, z / cam.fx))
        }
        o @ Projection::Orthographic { scale, .. } => {
            let (x, y, z) = ortho(o, p);
            Some((x, y, z, 1.0 / scale))
        }
    }
}

/// [`ShadowMap::lit`] up to the map: the facing test, the map sample at the nearest texel and
/// the slope-scaled bias.
fn query(
    light: &Light,
    proj: &Projection,
    params: &ShadowParams,
    res: u32,
    p: &Point3<f64>,
    n: &Vector3<f64>,
) -> Query {
    let (l, _) = light.incident(p);
    let len = n.norm();
    if len.is_nan() || len <= 0.0 {
        return Query::Known(false);
    }
    let ndl = n.dot(&l) / len;
    if ndl <= 0.0 {
        return Query::Known(false);
    }
    let Some((x, y, z, footprint)) = light_space(proj, p) else {
        return Query::Known(true);
    };
    let (xi, yi) = (floor(x + 0.5), floor(y + 0.5));
    let r = res as f64;
    if !(xi >= 0.0 && yi >= 0.0 && xi < r && yi < r) {
        return Query::Known(true);
    }
    let tan = ((1.0 - ndl * ndl).max(0.0).sqrt() / ndl).min(10.0);
    let bias = footprint * (params.bias_constant + params.bias_slope * tan);
    Query::Sample {
        x: xi as u32,
        y: yi as u32,
        threshold: z - bias,
    }
}

fn ortho(proj: &Projection, p: &Point3<f64>) -> (f64, f64, f64) {
    match proj {
        Projection::Orthographic {
            origin,
            ax,
            ay,
            az,
            scale,
            c,
        } => {
            let d = p - origin;
            (d.dot(ax) * scale + c, d.dot(ay) * scale + c, d.dot(az))
        }
        Projection::Perspective(_) => (f64::NAN, f64::NAN, f64::NAN),
    }
}
