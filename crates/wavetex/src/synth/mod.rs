//! `wavetex synth`: synthetic `wavetex-capture/1` folders rendered by the project's own renderer,
//! with known ground truth.
//!
//! [`SynthParams`] picks a procedural [`shapes::Shape`] (or a mesh file), the turntable
//! [`scene::Rig`], the [`scene::Materials`] and the [`scene::Effects`] the method's models cannot
//! represent, and the filters ([`Filter`]: crossed circular or linear polarizers, or none).
//! [`synthesize`] renders every view (unfiltered = diffuse + specular, filtered =
//! transmittance x (R_d x diffuse + leak x specular) with `R_d` the crossed filters' response to
//! the diffuse's Fresnel polarization ([`crate::polarization`]: 1 for circular, `1 + P cos 2 phi`
//! for linear); with `parallel`, also transmittance x (`(2 - R_d)` x diffuse + 2 x specular)), the
//! white reference, the object masks, held-out novel and relit views, and writes `capture.json`
//! (its `separation` the filter's kind), `heldout.json` and `truth.json`, and the true diffuse
//! of every captured view (`truth/diffuse/NAME.exr`, linear float, no noise) for
//! [`crate::sepreport`]. Deterministic for a seed: the noise of view `k` comes from its own
//! seeded stream.

pub mod scene;
pub mod shapes;

use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;
use serde::Serialize;
use serde_json::json;
use wavetex_capture::spec::{CameraDoc, CaptureDoc, LightDoc, ViewDoc, ViewsDoc, WhiteDoc, FORMAT};
use wavetex_geometry::{Camera, Light, Mesh, ShadowMap, ShadowParams};
use wavetex_reflectance::model::{lambert, torrance_sparrow};
use wavetex_render::{render_surface, RenderParams, SurfaceHit};

pub use scene::{Coat, Effects, Lobe, Materials, Pattern, Rig};
pub use shapes::Shape;

use crate::io::{srgb_encode, write_png_atomic, PngDepth};
use crate::polarization::{crossed, diffuse_dop, emission, Filter};
use crate::Error;

/// Everything `synthesize` needs; `Default` is the demo's capture.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SynthParams {
    /// Procedural shape, used when `mesh_file` is `None`.
    pub shape: Shape,
    /// Mesh file (OBJ/PLY) to use instead of a procedural shape.
    pub mesh_file: Option<PathBuf>,
    /// Tessellation of procedural shapes: rings (latitude steps); segments = 2 x rings.
    pub rings: u32,
    /// Write a mesh of about this many triangles (the rendered surface simplified) as the
    /// capture's mesh, and render the images from a surface at least 8 times finer
    /// ([`shapes::render_rings`], [`shapes::capture_mesh`]); `truth.json` then records the fine
    /// normal at every written vertex. `None`: the rendered mesh is written.
    pub mesh_faces: Option<u32>,
    /// Number of turntable views, evenly spaced over 360 degrees.
    pub views: u32,
    /// Camera and light rig.
    pub rig: Rig,
    /// Reflectance of the object.
    pub materials: Materials,
    /// Effects outside the models.
    pub effects: Effects,
    /// Per-channel transmittance of the crossed filters (the white reference measures it).
    pub transmittance: [f64; 3],
    /// The filters in front of the light and the camera (`--filter`).
    pub filter: Filter,
    /// Refractive index of the object's surface (the diffuse's Fresnel polarization).
    pub ior: f64,
    /// Transmission axis of the camera's crossed linear polarizer, degrees from the image's +x
    /// toward +y ([`Filter::Linear`]).
    pub analyzer_deg: f64,
    /// Also photograph through parallel linear polarizers ([`Filter::Linear`] only).
    pub parallel: bool,
    /// Write held-out novel (halfway angles) and relit (light turned 25 degrees) views.
    pub heldout: bool,
    /// Sub-samples per pixel side (antialiasing).
    pub samples_per_axis: u32,
    /// Seed of the sensor noise.
    pub seed: u64,
}

impl Default for SynthParams {
    fn default() -> Self {
        Self {
            shape: Shape::Blob,
            mesh_file: None,
            rings: 16,
            mesh_faces: None,
            views: 24,
            rig: Rig::default(),
            materials: Materials::default(),
            effects: Effects::default(),
            transmittance: [0.7, 0.75, 0.72],
            filter: Filter::Circular,
            ior: crate::polarization::DEFAULT_IOR,
            analyzer_deg: 0.0,
            parallel: false,
            heldout: true,
            samples_per_axis: 4,
            seed: 1,
        }
    }
}

/// What `synthesize` wrote.
#[derive(Debug, Clone)]
pub struct SynthOutput {
    /// The capture folder.
    pub dir: PathBuf,
    /// `capture.json`.
    pub capture_json: PathBuf,
    /// `heldout.json`, when held-out views were written.
    pub heldout_json: Option<PathBuf>,
}

/// One rendering condition of the synthetic capture.
struct Condition {
    name: String,
    camera: Camera,
    light: Light,
    deg: f64,
    heldout: bool,
}

/// Linear radiance images of one condition (premultiplied by coverage): diffuse, specular, and
/// the diffuse times the crossed filters' response to its polarization.
struct Layers {
    diffuse: Vec<[f32; 3]>,
    specular: Vec<[f32; 3]>,
    crossed_diffuse: Vec<[f32; 3]>,
}

fn build_mesh(params: &SynthParams) -> Result<Mesh, Error> {
    match &params.mesh_file {
        Some(path) => Ok(Mesh::load(path)?),
        None => {
            let rings = shapes::render_rings(params.rings, params.mesh_faces);
            let (pos, tris) = shapes::generate(params.shape, rings, rings * 2);
            Ok(Mesh::from_triangles(pos, tris)?)
        }
    }
}

fn conditions(params: &SynthParams) -> Vec<Condition> {
    let n = params.views.max(1);
    let step = 360.0 / f64::from(n);
    let mut out = Vec::new();
    for k in 0..n {
        let deg = step * f64::from(k);
        let (camera, light) = params.rig.view(deg, 0.0);
        out.push(Condition {
            name: format!("{k:03}"),
            camera,
            light,
            deg,
            heldout: false,
        });
    }
    if params.heldout {
        // Novel views halfway between captured ones, spread over the turn.
        for (i, k) in (0..n).step_by((n as usize / 4).max(1)).enumerate() {
            let deg = step * (f64::from(k) + 0.5);
            let (camera, light) = params.rig.view(deg, 0.0);
            out.push(Condition {
                name: format!("novel{i:03}"),
                camera,
                light,
                deg,
                heldout: true,
            });
        }
        for (i, k) in (0..n).step_by((n as usize / 2).max(1)).enumerate() {
            let deg = step * f64::from(k);
            let (camera, light) = params.rig.view(deg, 25.0);
            out.push(Condition {
                name: format!("relight{i:03}"),
                camera,
                light,
                deg,
                heldout: true,
            });
        }
    }
    out
}

fn render_layers(mesh: &Mesh, params: &SynthParams, cond: &Condition) -> Layers {
    let shadow = params
        .effects
        .shadows
        .then(|| ShadowMap::build(mesh, &cond.light, &ShadowParams::default()));
    let center = cond.camera.center();
    let mats = &params.materials;
    let fx = &params.effects;
    let ambient_e = {
        let (_, e) = cond.light.incident(&Point3::origin());
        e.map(|x| x * fx.ambient)
    };
    let rp = RenderParams {
        samples_per_axis: params.samples_per_axis,
    };
    let a = params.analyzer_deg.to_radians();
    let analyzer = cond
        .camera
        .world_to_camera
        .rotation
        .inverse_transform_vector(&Vector3::new(a.cos(), a.sin(), 0.0));
    let shade = |hit: &SurfaceHit| -> [[f32; 3]; 3] {
        let p = hit.position;
        let n: Vector3<f64> = hit.normal;
        let (l, e) = cond.light.incident(&p);
        let v = (center - p).normalize();
        let lit = shadow.as_ref().is_none_or(|s| s.lit(&p, &n));
        let kd = mats.kd(&p);
        let mut d = if lit {
            lambert(kd, e, n.dot(&l))
        } else {
            [0.0; 3]
        };
        for c in 0..3 {
            d[c] += kd[c] * ambient_e[c];
        }
        let s = if !lit {
            [0.0; 3]
        } else {
            match fx.lobe {
                Lobe::TorranceSparrow => {
                    torrance_sparrow(mats.ks_at(&p), mats.sigma(&p), e, &n, &l, &v)
                }
                Lobe::GgxFresnel { alpha, f0 } => {
                    let k = scene::ggx_lobe(alpha, f0, &n, &l, &v);
                    let ks = mats.ks_at(&p);
                    [ks[0] * e[0] * k, ks[1] * e[1] * k, ks[2] * e[2] * k]
                }
            }
        };
        let r = match params.filter {
            Filter::Linear => {
                let e = emission(&n, &v, &analyzer);
                crossed(Filter::Linear, diffuse_dop(params.ior, e.theta), e.cos_2phi)
                    .map_or(1.0, |r| r.diffuse)
            }
            _ => 1.0,
        };
        [
            d.map(|x| x as f32),
            s.map(|x| x as f32),
            d.map(|x| (x * r) as f32),
        ]
    };
    let img = render_surface(mesh, &cond.camera, &rp, &shade);
    let [diffuse, specular, crossed_diffuse] = img.layers;
    Layers {
        diffuse,
        specular,
        crossed_diffuse,
    }
}

/// Sensor model: exposure, noise, then the transfer curve into integer code values.
fn to_codes(lin: &[[f32; 3]], fx: &Effects, rng: &mut ChaCha8Rng) -> Vec<u16> {
    let noise = Normal::new(0.0, fx.noise.max(0.0)).ok();
    let mut out = Vec::with_capacity(lin.len() * 3);
    let top = if fx.quantize8 { 255.0 } else { 65535.0 };
    for px in lin {
        for &c in px {
            let mut x = f64::from(c) * fx.exposure;
            if let (Some(nz), true) = (noise.as_ref(), fx.noise > 0.0) {
                x += nz.sample(rng);
            }
            let code = (srgb_encode(x.clamp(0.0, 1.0)) * top).round();
            out.push(code as u16);
        }
    }
    out
}

/// Renders and writes a synthetic capture into `dir` (created; existing files are replaced).
pub fn synthesize(dir: &Path, params: &SynthParams) -> Result<SynthOutput, Error> {
    let mesh = build_mesh(params)?;
    let conds = conditions(params);
    if !(params.ior.is_finite() && params.ior > 1.0) {
        return Err(Error::option(
            "ior",
            format!("must be a refractive index above 1, got {}", params.ior),
        ));
    }
    if !params.analyzer_deg.is_finite() {
        return Err(Error::option("analyzer-deg", "not finite"));
    }
    if params.parallel && params.filter != Filter::Linear {
        return Err(Error::option(
            "parallel",
            "parallel-polarizer photographs need --filter linear",
        ));
    }
    let has_filtered = params.filter != Filter::None;
    for sub in [
        "unfiltered",
        "filtered",
        "parallel",
        "mask",
        "white",
        "truth/diffuse",
        "heldout/unfiltered",
        "heldout/filtered",
        "heldout/parallel",
        "heldout/mask",
    ] {
        let wanted = match sub {
            "filtered" | "heldout/filtered" | "white" => has_filtered,
            "parallel" | "heldout/parallel" => params.parallel,
            _ => true,
        };
        if !wanted {
            continue;
        }
        std::fs::create_dir_all(dir.join(sub)).map_err(|e| Error::io(dir.join(sub), e))?;
    }
    let depth = if params.effects.quantize8 {
        PngDepth::Eight
    } else {
        PngDepth::Sixteen
    };
    let size = params.rig.size;
    let fx = params.effects;
    let t = params.transmittance;
    conds
        .par_iter()
        .enumerate()
        .try_for_each(|(k, cond)| -> Result<(), Error> {
            let layers = render_layers(&mesh, params, cond);
            let unf: Vec<[f32; 3]> = layers
                .diffuse
                .iter()
                .zip(&layers.specular)
                .map(|(d, s)| [d[0] + s[0], d[1] + s[1], d[2] + s[2]])
                .collect();
            let l = fx.leak as f32;
            // Crossed filters: the diffuse as the analyzer passes it, the leaking specular.
            let fil: Vec<[f32; 3]> = layers
                .crossed_diffuse
                .iter()
                .zip(&layers.specular)
                .map(|(d, s)| std::array::from_fn(|c| t[c] as f32 * (d[c] + l * s[c])))
                .collect();
            // Parallel linear filters: the other half of the diffuse's polarization, and the
            // polarized specular passed whole (twice a depolarized reflection's share).
            let par: Vec<[f32; 3]> = (0..layers.diffuse.len())
                .map(|i| {
                    let (d, dc, s) = (
                        layers.diffuse[i],
                        layers.crossed_diffuse[i],
                        layers.specular[i],
                    );
                    std::array::from_fn(|c| t[c] as f32 * (2.0 * d[c] - dc[c] + (2.0 - l) * s[c]))
                })
                .collect();
            let mut rng = ChaCha8Rng::seed_from_u64(
                params.seed.wrapping_mul(1_000_003).wrapping_add(k as u64),
            );
            let prefix = if cond.heldout { "heldout/" } else { "" };
            let unf_codes = to_codes(&unf, &fx, &mut rng);
            // Drawn in the same order whatever the filter, so the unfiltered photographs of a
            // scene are the same for every filter.
            let fil_codes = to_codes(&fil, &fx, &mut rng);
            write_png_atomic(
                &dir.join(format!("{prefix}unfiltered/{}.png", cond.name)),
                size,
                size,
                3,
                depth,
                &unf_codes,
            )?;
            if has_filtered {
                write_png_atomic(
                    &dir.join(format!("{prefix}filtered/{}.png", cond.name)),
                    size,
                    size,
                    3,
                    depth,
                    &fil_codes,
                )?;
            }
            if params.parallel {
                let par_codes = to_codes(&par, &fx, &mut rng);
                write_png_atomic(
                    &dir.join(format!("{prefix}parallel/{}.png", cond.name)),
                    size,
                    size,
                    3,
                    depth,
                    &par_codes,
                )?;
            }
            if !cond.heldout {
                // The true diffuse as the unfiltered camera sees it (exposure, no noise), in
                // linear float: unclipped where the photographs would saturate.
                let e = fx.exposure as f32;
                let truth = crate::Rendered {
                    width: size,
                    height: size,
                    rgb: layers.diffuse.iter().map(|d| d.map(|x| x * e)).collect(),
                    alpha: vec![1.0; layers.diffuse.len()],
                };
                crate::io::write_rendered_exr(
                    &dir.join(format!("truth/diffuse/{}.exr", cond.name)),
                    &truth,
                    true,
                )?;
            }
            // Mask: 255 where the pixel centre sees the object (like the fixtures' masks).
            let centre = render_surface(
                &mesh,
                &cond.camera,
                &RenderParams {
                    samples_per_axis: 1,
                },
                &|_: &SurfaceHit| -> [[f32; 3]; 0] { [] },
            );
            let mask: Vec<u16> = centre
                .alpha
                .iter()
                .map(|&a| if a > 0.5 { 255 } else { 0 })
                .collect();
            write_png_atomic(
                &dir.join(format!("{prefix}mask/{}.png", cond.name)),
                size,
                size,
                1,
                PngDepth::Eight,
                &mask,
            )?;
            Ok(())
        })?;
    // White reference: a matte white target filling the frame, without and with the filters.
    let white = 0.8f32;
    let w_unf = vec![[white; 3]; (size * size) as usize];
    let w_fil: Vec<[f32; 3]> = w_unf
        .iter()
        .map(|_| {
            [
                white * t[0] as f32,
                white * t[1] as f32,
                white * t[2] as f32,
            ]
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed ^ 0x5eed_0fff);
    let clean = Effects {
        exposure: 1.0,
        ..fx
    };
    if has_filtered {
        write_png_atomic(
            &dir.join("white/unfiltered.png"),
            size,
            size,
            3,
            depth,
            &to_codes(&w_unf, &clean, &mut rng),
        )?;
        write_png_atomic(
            &dir.join("white/filtered.png"),
            size,
            size,
            3,
            depth,
            &to_codes(&w_fil, &clean, &mut rng),
        )?;
    }
    // Mesh, JSON documents.
    let written = shapes::capture_mesh(&mesh, params.mesh_faces)?;
    let mesh_path = dir.join("mesh.obj");
    crate::io::write_obj_atomic(&mesh_path, &written.mesh)?;
    if written.fine_normals.is_some() {
        // The surface the images were rendered from, for `build --normals-from` (not part of
        // the capture: a scanner's full-resolution mesh next to the decimated one).
        crate::io::write_obj_atomic(&dir.join("fine.obj"), &mesh)?;
    }
    let view_doc = |c: &Condition, prefix: &str| ViewDoc {
        name: c.name.clone(),
        camera: CameraDoc::from(&c.camera),
        light: LightDoc::from(&c.light),
        unfiltered: format!("{prefix}unfiltered/{}.png", c.name),
        filtered: has_filtered.then(|| format!("{prefix}filtered/{}.png", c.name)),
        parallel: params
            .parallel
            .then(|| format!("{prefix}parallel/{}.png", c.name)),
        separation: None,
        turntable_deg: Some(c.deg),
    };
    // Circular is the format's default: its captures read as they always did.
    let kind = (params.filter != Filter::Circular).then(|| params.filter.name().to_string());
    let capture = CaptureDoc {
        format: FORMAT.into(),
        mesh: "mesh.obj".into(),
        encoding: Some("srgb".into()),
        white_reference: has_filtered.then(|| WhiteDoc {
            unfiltered: "white/unfiltered.png".into(),
            filtered: "white/filtered.png".into(),
        }),
        filtered_gain: None,
        background: None,
        separation: kind.clone(),
        analyzer_deg: (params.filter == Filter::Linear).then_some(params.analyzer_deg),
        views: conds
            .iter()
            .filter(|c| !c.heldout)
            .map(|c| view_doc(c, ""))
            .collect(),
    };
    let capture_json = dir.join("capture.json");
    crate::io::write_json_atomic(&capture_json, &capture)?;
    let heldout_json = if params.heldout {
        let views = ViewsDoc {
            separation: kind.clone(),
            views: conds
                .iter()
                .filter(|c| c.heldout)
                .map(|c| view_doc(c, "heldout/"))
                .collect(),
        };
        let p = dir.join("heldout.json");
        crate::io::write_json_atomic(&p, &views)?;
        Some(p)
    } else {
        None
    };
    // The true parameter maps, sampled at the mesh vertices (`mesh.obj` order): the albedo,
    // sigma and K_s functions are `Materials::kd`, `Materials::sigma` and `Materials::ks_at`
    // (`ks` is the first coat's; `ks_vertices` is there when a second coat is).
    let mats = &params.materials;
    let kd_vertices: Vec<[f64; 3]> = written.mesh.positions.iter().map(|p| mats.kd(p)).collect();
    let sigma_vertices: Vec<f64> = written
        .mesh
        .positions
        .iter()
        .map(|p| mats.sigma(p))
        .collect();
    let ks_vertices: Option<Vec<[f64; 3]>> = mats.second_coat.is_some().then(|| {
        written
            .mesh
            .positions
            .iter()
            .map(|p| mats.ks_at(p))
            .collect()
    });
    let mut truth = json!({
        "renderer": "wavetex synth",
        "params": params,
        "filtered_gain": t.map(|x| 1.0 / x),
        "ks": mats.ks,
        "filter": params.filter.name(),
        "ior": params.ior,
        "diffuse_images": "truth/diffuse/{name}.exr",
        "kd_vertices": kd_vertices,
        "sigma_vertices": sigma_vertices,
    });
    if let Some(ks) = ks_vertices {
        truth["ks_vertices"] = json!(ks);
    }
    if let Some(fine) = &written.fine_normals {
        // The normal of the rendered (fine) surface at every vertex of `mesh.obj`.
        let fine: Vec<[f64; 3]> = fine.iter().map(|n| [n.x, n.y, n.z]).collect();
        truth["rendered_faces"] = json!(written.fine_faces);
        truth["mesh_faces"] = json!(written.mesh.triangles.len());
        truth["fine_normal_vertices"] = json!(fine);
        truth["fine_mesh"] = json!("fine.obj");
    }
    crate::io::write_json_atomic(&dir.join("truth.json"), &truth)?;
    Ok(SynthOutput {
        dir: dir.to_path_buf(),
        capture_json,
        heldout_json,
    })
}
