//! Shadow maps: is a surface point lit by a light?
//!
//! [`ShadowMap::build`] rasterizes the mesh's depth from the light with the same watertight
//! rasterizer as the views: a perspective map from a point light aimed at the mesh's bounding
//! sphere (field of view just covering it, at most 150 degrees), or an orthographic map along a
//! directional light. [`ShadowMap::lit`] compares a point's light-space depth with the map at the
//! nearest texel using a slope-scaled bias (one texel's footprint times `1 + bias_slope * tan θ`).

use nalgebra::{Point3, Vector3};

use crate::camera::Camera;
use crate::fastmath::floor;
use crate::light::Light;
use crate::mesh::Mesh;
use crate::raster::{rasterize_depth, scan_depth, RasterParams, ScreenTri};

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

impl ShadowMap {
    /// Builds the map for `mesh` lit by `light`.
    pub fn build(mesh: &Mesh, light: &Light, params: &ShadowParams) -> ShadowMap {
        let res = params.resolution.max(1);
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
                let depth = rasterize_depth(
                    mesh,
                    &cam,
                    &RasterParams {
                        samples_per_axis: 1,
                        near: 1e-6 * r,
                        cull_back_faces: params.cull_back_faces,
                    },
                );
                ShadowMap {
                    light: *light,
                    res,
                    depth,
                    proj: Projection::Perspective(cam),
                    params: params.clone(),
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
                let depth = scan_depth(&tris, res, res, 1, false);
                ShadowMap {
                    light: *light,
                    res,
                    depth,
                    proj,
                    params: params.clone(),
                }
            }
        }
    }

    /// Map resolution.
    pub fn resolution(&self) -> u32 {
        self.res
    }

    /// Light-space `(x, y, depth, texel footprint)` of a world point.
    fn light_space(&self, p: &Point3<f64>) -> Option<(f64, f64, f64, f64)> {
        match &self.proj {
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

    /// Whether `p` (surface normal `n`) receives light: `false` when the surface faces away from
    /// the light or something nearer to the light covers it; `true` outside the map.
    pub fn lit(&self, p: &Point3<f64>, n: &Vector3<f64>) -> bool {
        let (l, _) = self.light.incident(p);
        let len = n.norm();
        if len.is_nan() || len <= 0.0 {
            return false;
        }
        let ndl = n.dot(&l) / len;
        if ndl <= 0.0 {
            return false;
        }
        let Some((x, y, z, footprint)) = self.light_space(p) else {
            return true;
        };
        let (xi, yi) = (floor(x + 0.5), floor(y + 0.5));
        let r = self.res as f64;
        if !(xi >= 0.0 && yi >= 0.0 && xi < r && yi < r) {
            return true;
        }
        let d = self.depth[yi as usize * self.res as usize + xi as usize] as f64;
        let tan = ((1.0 - ndl * ndl).max(0.0).sqrt() / ndl).min(10.0);
        let bias = footprint * (self.params.bias_constant + self.params.bias_slope * tan);
        z - bias <= d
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
