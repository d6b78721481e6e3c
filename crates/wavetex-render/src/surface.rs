//! Per-sub-sample surface shading: rasterize the mesh with `n x n` sub-samples per pixel, call a
//! shader at every covered sub-sample, and average. Uncovered sub-samples contribute nothing, so
//! each layer is premultiplied by the pixel's coverage (`alpha`): composite over a background `b`
//! as `layer + (1 - alpha) * b`, exactly like an antialiased photograph of the object.

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use wavetex_geometry::{rasterize, Camera, Mesh, RasterParams};

/// Options of the surface renderer.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderParams {
    /// Sub-samples per pixel axis (1 = pixel centre only).
    pub samples_per_axis: u32,
}

impl Default for RenderParams {
    fn default() -> Self {
        Self {
            samples_per_axis: 4,
        }
    }
}

/// What a shader sees at one covered sub-sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceHit {
    /// Triangle id.
    pub tri: u32,
    /// Perspective-correct barycentrics in the triangle.
    pub bary: [f32; 3],
    /// World position.
    pub position: Point3<f64>,
    /// Interpolated unit normal.
    pub normal: Vector3<f64>,
}

/// `N` premultiplied linear RGB layers and the coverage of every pixel (row-major).
#[derive(Debug, Clone, PartialEq)]
pub struct SurfaceImage<const N: usize> {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// The shader's outputs averaged over each pixel's sub-samples (uncovered ones count as 0).
    pub layers: [Vec<[f32; 3]>; N],
    /// Fraction of covered sub-samples per pixel.
    pub alpha: Vec<f32>,
}

/// Renders `mesh` seen by `camera`, shading each covered sub-sample with `shade`.
/// Deterministic: rows are shaded in parallel, each pixel's sum in a fixed order.
pub fn render_surface<const N: usize, F>(
    mesh: &Mesh,
    camera: &Camera,
    params: &RenderParams,
    shade: &F,
) -> SurfaceImage<N>
where
    F: Fn(&SurfaceHit) -> [[f32; 3]; N] + Sync,
{
    let n = params.samples_per_axis.max(1);
    let raster = rasterize(
        mesh,
        camera,
        &RasterParams {
            samples_per_axis: n,
            ..RasterParams::default()
        },
    );
    let (w, h) = (camera.width as usize, camera.height as usize);
    let inv = 1.0 / (n * n) as f32;
    type Row<const N: usize> = (Vec<[[f32; 3]; N]>, Vec<f32>);
    let rows: Vec<Row<N>> = (0..h)
        .into_par_iter()
        .map(|y| {
            let mut acc = vec![[[0.0f32; 3]; N]; w];
            let mut alpha = vec![0.0f32; w];
            for x in 0..w {
                let mut hits = 0u32;
                for s in raster.samples(x as u32, y as u32) {
                    if !s.is_hit() {
                        continue;
                    }
                    hits += 1;
                    let b = s.bary.map(f64::from);
                    let t = s.tri as usize;
                    let hit = SurfaceHit {
                        tri: s.tri,
                        bary: s.bary,
                        position: mesh.point_at(t, b),
                        normal: mesh.normal_at(t, b),
                    };
                    let v = shade(&hit);
                    for (a, l) in acc[x].iter_mut().zip(v.iter()) {
                        for c in 0..3 {
                            a[c] += l[c];
                        }
                    }
                }
                for a in acc[x].iter_mut() {
                    for c in a.iter_mut() {
                        *c *= inv;
                    }
                }
                alpha[x] = hits as f32 * inv;
            }
            (acc, alpha)
        })
        .collect();
    let mut layers: [Vec<[f32; 3]>; N] = std::array::from_fn(|_| Vec::with_capacity(w * h));
    let mut alpha = Vec::with_capacity(w * h);
    for (acc, a) in rows {
        for px in acc {
            for (k, l) in px.into_iter().enumerate() {
                layers[k].push(l);
            }
        }
        alpha.extend(a);
    }
    SurfaceImage {
        width: camera.width,
        height: camera.height,
        layers,
        alpha,
    }
}
