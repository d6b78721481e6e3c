//! Synthetic captures rendered with exactly the crate's models: texels on a sphere, procedural
//! `K_d`, known `K_s` and smoothly varying `sigma`, a turntable of views with a point light near
//! the camera (cycling through three offsets), and a small occluder sphere casting shadows.
#![allow(dead_code)]

use nalgebra::{Point3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr_free::gauss;
use wavetex_geometry::Light;
use wavetex_reflectance::{
    lambert, torrance_sparrow_geom, FitInput, ShadingGeometry, TexelGraph, ViewCondition,
};

/// Box–Muller normal deviates from a seeded RNG (no extra dependency).
mod rand_distr_free {
    use rand::Rng;
    pub fn gauss<R: Rng>(rng: &mut R) -> f64 {
        let u1: f64 = rng.random::<f64>().max(1e-300);
        let u2: f64 = rng.random::<f64>();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

pub struct Synthetic {
    pub n_lat: usize,
    pub n_lon: usize,
    pub positions: Vec<Point3<f64>>,
    pub normals: Vec<Vector3<f64>>,
    pub views: Vec<ViewCondition>,
    pub diffuse: Vec<[f32; 3]>,
    pub specular: Vec<[f32; 3]>,
    pub weight: Vec<f32>,
    pub lit: Vec<bool>,
    pub offsets: Vec<u32>,
    pub neighbors: Vec<u32>,
    pub kd: Vec<[f64; 3]>,
    pub ks: Vec<[f64; 3]>,
    pub sigma: Vec<f64>,
}

impl Synthetic {
    pub fn input(&self) -> FitInput<'_> {
        FitInput {
            positions: &self.positions,
            normals: &self.normals,
            views: &self.views,
            diffuse: &self.diffuse,
            specular: &self.specular,
            weight: &self.weight,
            lit: &self.lit,
            graph: TexelGraph {
                offsets: &self.offsets,
                neighbors: &self.neighbors,
            },
        }
    }
}

/// A small sphere in front of the object (toward the view at phi = 0), above the line of sight,
/// so that it shadows the object from the lights of the first views. It is not drawn into the
/// images (only `lit` and the shading see it).
pub const OCCLUDER_CENTER: [f64; 3] = [0.0, 0.9, 1.5];
pub const OCCLUDER_RADIUS: f64 = 0.3;

/// Whether the segment from `p` to `light` hits the occluder sphere.
pub fn occluded(p: &Point3<f64>, light: &Point3<f64>) -> bool {
    let c = Point3::from(Vector3::from(OCCLUDER_CENTER));
    let d = light - p;
    let len = d.norm();
    let u = d / len;
    let oc = c - p;
    let t = oc.dot(&u).clamp(0.0, len);
    ((p + u * t) - c).norm() < OCCLUDER_RADIUS
}

/// Builds the synthetic capture: `passes` (1..=3) full turntable rotations of `n_views` views
/// each, every pass with its own light offset from the camera (so `passes * n_views` views);
/// `noise` is the standard deviation of Gaussian noise added to every diffuse and specular
/// value (seeded).
pub fn sphere(
    n_lat: usize,
    n_lon: usize,
    n_views: usize,
    passes: usize,
    noise: f64,
    seed: u64,
) -> Synthetic {
    sphere_with(n_lat, n_lon, n_views, passes, noise, seed, |_, lon| {
        ([0.15, 0.12, 0.10], 0.11 + 0.03 * lon.sin())
    })
}

/// [`sphere`] with the specular `(K_s, sigma)` of each texel given by `coat(lat, lon)`.
pub fn sphere_with(
    n_lat: usize,
    n_lon: usize,
    n_views: usize,
    passes: usize,
    noise: f64,
    seed: u64,
    coat: impl Fn(f64, f64) -> ([f64; 3], f64),
) -> Synthetic {
    let n = n_lat * n_lon;
    let mut positions = Vec::with_capacity(n);
    let mut kd = Vec::with_capacity(n);
    let mut ks = Vec::with_capacity(n);
    let mut sigma = Vec::with_capacity(n);
    for i in 0..n_lat {
        let lat = -1.3 + 2.6 * (i as f64 + 0.5) / n_lat as f64;
        for j in 0..n_lon {
            let lon = 2.0 * std::f64::consts::PI * j as f64 / n_lon as f64;
            positions.push(Point3::new(
                lat.cos() * lon.cos(),
                lat.sin(),
                lat.cos() * lon.sin(),
            ));
            kd.push([
                0.35 + 0.2 * (3.0 * lon).sin() * (2.0 * lat).cos(),
                0.4 + 0.15 * (5.0 * lat).cos(),
                0.25 + 0.1 * (lon + lat).sin(),
            ]);
            let (k, w) = coat(lat, lon);
            ks.push(k);
            sigma.push(w);
        }
    }
    let normals: Vec<Vector3<f64>> = positions.iter().map(|p| p.coords).collect();
    let offsets_cam = [[1.0, 0.3], [-0.4, 0.9], [-0.7, -0.7]];
    let views: Vec<ViewCondition> = (0..n_views * passes.clamp(1, 3))
        .map(|v| {
            let phi = 2.0 * std::f64::consts::PI * (v % n_views) as f64 / n_views as f64;
            let c = Point3::new(3.5 * phi.sin(), 0.3, 3.5 * phi.cos());
            let right = Vector3::new(phi.cos(), 0.0, -phi.sin());
            let up = Vector3::y();
            let o = offsets_cam[v / n_views];
            ViewCondition {
                camera_center: c,
                light: Light::Point {
                    position: c + right * o[0] + up * o[1],
                    intensity: [20.0, 20.0, 20.0],
                },
            }
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let m = n * views.len();
    let mut diffuse = vec![[0.0f32; 3]; m];
    let mut specular = vec![[0.0f32; 3]; m];
    let mut weight = vec![0.0f32; m];
    let mut lit = vec![true; m];
    for (v, view) in views.iter().enumerate() {
        let Light::Point { position: lp, .. } = view.light else {
            unreachable!()
        };
        for t in 0..n {
            let idx = v * n + t;
            let (g, e) =
                ShadingGeometry::at(&positions[t], &normals[t], &view.camera_center, &view.light)
                    .unwrap();
            if g.cos_r <= 0.0 {
                continue; // back-facing: weight 0
            }
            weight[idx] = 1.0;
            lit[idx] = !occluded(&positions[t], &lp);
            let (d, s) = if lit[idx] {
                (
                    lambert(kd[t], e, g.cos_i),
                    torrance_sparrow_geom(ks[t], sigma[t], e, &g),
                )
            } else {
                ([0.0; 3], [0.0; 3])
            };
            for c in 0..3 {
                let (nd, ns) = if noise > 0.0 {
                    (noise * gauss(&mut rng), noise * gauss(&mut rng))
                } else {
                    (0.0, 0.0)
                };
                diffuse[idx][c] = (d[c] + nd) as f32;
                specular[idx][c] = (s[c] + ns) as f32;
            }
        }
    }
    // 4-neighbour grid graph, wrapping in longitude.
    let mut offsets = vec![0u32];
    let mut neighbors = Vec::new();
    for i in 0..n_lat {
        for j in 0..n_lon {
            if i > 0 {
                neighbors.push(((i - 1) * n_lon + j) as u32);
            }
            if i + 1 < n_lat {
                neighbors.push(((i + 1) * n_lon + j) as u32);
            }
            neighbors.push((i * n_lon + (j + n_lon - 1) % n_lon) as u32);
            neighbors.push((i * n_lon + (j + 1) % n_lon) as u32);
            offsets.push(neighbors.len() as u32);
        }
    }
    Synthetic {
        n_lat,
        n_lon,
        positions,
        normals,
        views,
        diffuse,
        specular,
        weight,
        lit,
        offsets,
        neighbors,
        kd,
        ks,
        sigma,
    }
}
