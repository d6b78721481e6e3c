//! Diffuse/specular separations (issue #17, the paper's Table 1 rows: circular and linear
//! polarizers, Nishino's viewpoint-based and Sato's colour-based separations).
//!
//! The polarizer separations take the diffuse reflection from the filtered (crossed-polarizer)
//! photographs, `I_d = gain * I_crossed`, as unwrapping does
//! ([`wavetex_capture::unwrap()`]; with a parallel-polarizer photograph the specular is
//! `gain/2 * (I_parallel - I_crossed)`, else `I_unfiltered - I_d`):
//!
//! - [`Separation::Circular`] (the paper's): that split as it is.
//! - [`Separation::Linear`] (Shibata's crossed linear polarizers): the same split, then, unless
//!   [`SeparationParams::linear_ior`] is 0, corrected for the diffuse reflection's own partial
//!   linear polarization ([`crate::polarization`]): per texel-view the crossed analyzer passed
//!   `1 + P(theta) cos 2 phi` of the diffuse (`theta` the exit angle from the mesh normal, `phi`
//!   the angle between the plane of emission and the analyzer's axis, `analyzer_deg` of the
//!   capture), so the diffuse is divided by it and the difference moved back to the specular.
//!
//! The two others use only the UNFILTERED photographs, after unwrapping, and replace the
//! unwrapped `diffuse` and `specular` by an estimate from `unfiltered` alone, before the
//! reflectance fit:
//!
//! - [`Separation::Multiview`]: per texel, the albedo is a robust low percentile
//!   ([`SeparationParams::percentile`]) over its observed, lit views of the ratio
//!   `unfiltered / (E * max(0, n.l))` (per channel; `E` the light's irradiance at the texel, `n`
//!   the mesh normal): a highlight only ever adds light, so the views where the texel is least
//!   bright relative to its Lambertian shading are the least specular ones. The diffuse in each
//!   view is that albedo times the view's shading; the specular is `max(0, unfiltered - diffuse)`
//!   and the diffuse is then `unfiltered - specular`, so the two always sum to the photograph.
//! - [`Separation::Color`]: the dichromatic model. Dividing each observation by the light's
//!   colour (its intensity's RGB, normalized to mean 1) makes the specular component grey; the
//!   body colour of a texel is the direction of its multiview albedo (its least specular views),
//!   and each observation is split into body and grey components by non-negative least squares in
//!   RGB. Where the body colour lies within [`SeparationParams::min_angle_deg`] of the light's
//!   colour the split is ill-conditioned: such texels keep the multiview split, and when more than
//!   [`SeparationParams::max_ambiguous_fraction`] of the texels are such, the separation is refused
//!   with [`SeparationError::ColoursTooClose`], which reports the median angle in degrees.
//!
//! Views where a texel is unobserved are left as they are; views where it is not lit (cast
//! shadow, or facing away from the light) have no specular reflection, so their whole unfiltered
//! value is diffuse. Every texel is computed independently, so the output does not depend on the
//! thread count.

use rayon::prelude::*;
use wavetex_geometry::{Light, TexelViews};

/// How the diffuse and specular reflections are separated (`--separation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Separation {
    /// Crossed circular polarizers: the filtered photographs are the diffuse (the paper's).
    #[default]
    Circular,
    /// Crossed linear polarizers (Shibata's), corrected for the diffuse's Fresnel polarization.
    Linear,
    /// Sato's dichromatic separation from the unfiltered photographs and the light's colour.
    Color,
    /// Nishino-style viewpoint separation from the unfiltered photographs.
    Multiview,
}

impl Separation {
    /// The option's spelling.
    pub fn name(self) -> &'static str {
        match self {
            Separation::Circular => "circular",
            Separation::Linear => "linear",
            Separation::Color => "color",
            Separation::Multiview => "multiview",
        }
    }
}

impl Separation {
    /// Whether the separation reads the filtered (crossed-polarizer) photographs.
    pub fn needs_filtered(self) -> bool {
        matches!(self, Separation::Circular | Separation::Linear)
    }

    /// The separation that matches a capture's kind (`none` has none: it needs `color` or
    /// `multiview`, chosen by the user).
    pub fn for_kind(kind: wavetex_capture::spec::SeparationKind) -> Option<Separation> {
        use wavetex_capture::spec::SeparationKind as K;
        match kind {
            K::Circular => Some(Separation::Circular),
            K::Linear => Some(Separation::Linear),
            K::None => None,
        }
    }
}

impl std::str::FromStr for Separation {
    type Err = SeparationError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "circular" => Ok(Separation::Circular),
            "linear" => Ok(Separation::Linear),
            "color" | "colour" => Ok(Separation::Color),
            "multiview" => Ok(Separation::Multiview),
            other => Err(SeparationError::Unknown(other.to_string())),
        }
    }
}

/// Settings of the unfiltered-only separations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeparationParams {
    /// Low percentile (0..1) of the shading-normalized brightness taken as the albedo.
    pub percentile: f64,
    /// Views with `n.l` below this are not used for the albedo (the ratio is unstable there).
    pub min_cos: f64,
    /// Least angle (degrees) between a texel's body colour and the light's colour for the
    /// colour split.
    pub min_angle_deg: f64,
    /// Largest fraction of texels (with an albedo) whose colour is too close to the light's
    /// before [`Separation::Color`] is refused.
    pub max_ambiguous_fraction: f64,
    /// Refractive index of the surface for [`Separation::Linear`]'s correction of the diffuse
    /// reflection's Fresnel polarization; 0 turns the correction off (plain Shibata).
    pub linear_ior: f64,
}

impl Default for SeparationParams {
    fn default() -> Self {
        Self {
            percentile: 0.5,
            min_cos: 0.15,
            min_angle_deg: 3.0,
            max_ambiguous_fraction: 0.5,
            linear_ior: crate::polarization::DEFAULT_IOR,
        }
    }
}

/// Why a separation could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SeparationError {
    /// The option named no known separation.
    #[error("unknown separation {0:?} (expected circular, linear, color or multiview)")]
    Unknown(String),
    /// A setting is out of range.
    #[error("separation setting {field}: {message}")]
    BadParam {
        /// The field of [`SeparationParams`].
        field: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The light of a view has no usable colour (a channel zero, negative or not finite).
    #[error("views[{view}].light.intensity: {intensity:?} has a zero, negative or non-finite channel; the colour separation needs the light's colour")]
    LightColour {
        /// The view's index.
        view: usize,
        /// Its light's intensity.
        intensity: [f64; 3],
    },
    /// The object's colours are too close to the light's colour for the dichromatic model.
    #[error("colour separation refused: {ambiguous} of {total} texels have a body colour within {min_angle_deg} degrees of the light's colour (median angle {median_angle_deg:.2} degrees); use --separation multiview or circular")]
    ColoursTooClose {
        /// Texels under the angle.
        ambiguous: usize,
        /// Texels with an albedo estimate.
        total: usize,
        /// The threshold.
        min_angle_deg: f64,
        /// Median angle between body and light colour over the texels, degrees.
        median_angle_deg: f64,
    },
}

/// What the separation works on (all texel-view arrays view-major, `[view * n_texels + texel]`).
pub struct SeparationInput<'a> {
    /// Unfiltered observations.
    pub unfiltered: &'a TexelViews,
    /// Weight per texel-view (0 = unobserved).
    pub weight: &'a [f32],
    /// Lit (not in cast shadow) per texel-view.
    pub lit: &'a [bool],
    /// Texel positions (object frame, as the fit uses them).
    pub positions: &'a [nalgebra::Point3<f64>],
    /// Texel normals.
    pub normals: &'a [nalgebra::Vector3<f64>],
    /// Light of each view.
    pub lights: &'a [Light],
}

/// A separation's output.
#[derive(Debug, Clone)]
pub struct Separated {
    /// Diffuse per texel-view.
    pub diffuse: TexelViews,
    /// Specular per texel-view (`unfiltered - diffuse`).
    pub specular: TexelViews,
    /// Texels that got an albedo estimate (at least one observed, lit view).
    pub estimated_texels: usize,
    /// Texels where the colour split fell back to the multiview split ([`Separation::Color`]).
    pub ambiguous_texels: usize,
}

fn check(params: &SeparationParams) -> Result<(), SeparationError> {
    let bad = |field, message: String| Err(SeparationError::BadParam { field, message });
    if !(params.percentile.is_finite() && (0.0..=1.0).contains(&params.percentile)) {
        return bad(
            "percentile",
            format!("must be in [0, 1], got {}", params.percentile),
        );
    }
    if !(params.min_cos.is_finite() && (0.0..1.0).contains(&params.min_cos)) {
        return bad(
            "min_cos",
            format!("must be in [0, 1), got {}", params.min_cos),
        );
    }
    if !(params.min_angle_deg.is_finite() && (0.0..90.0).contains(&params.min_angle_deg)) {
        return bad(
            "min_angle_deg",
            format!("must be in [0, 90), got {}", params.min_angle_deg),
        );
    }
    if !(params.linear_ior == 0.0 || (params.linear_ior.is_finite() && params.linear_ior > 1.0)) {
        return bad(
            "linear_ior",
            format!(
                "0 (no correction) or a refractive index above 1, got {}",
                params.linear_ior
            ),
        );
    }
    if !(params.max_ambiguous_fraction.is_finite()
        && (0.0..=1.0).contains(&params.max_ambiguous_fraction))
    {
        return bad(
            "max_ambiguous_fraction",
            format!("must be in [0, 1], got {}", params.max_ambiguous_fraction),
        );
    }
    Ok(())
}

/// Linear-interpolated `p`-quantile of `v` (sorted in place); `v` non-empty.
fn quantile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let x = p * (v.len() - 1) as f64;
    let i = x.floor() as usize;
    let j = (i + 1).min(v.len() - 1);
    let f = x - i as f64;
    v[i] * (1.0 - f) + v[j] * f
}

/// Per texel-view: the Lambertian shading `E * max(0, n.l)` per channel.
fn shading(input: &SeparationInput<'_>, view: usize, texel: usize) -> [f64; 3] {
    let (l, e) = input.lights[view].incident(&input.positions[texel]);
    let c = input.normals[texel].dot(&l).max(0.0);
    e.map(|x| x * c)
}

/// Cosine between the texel's normal and the view's light direction.
fn cos_light(input: &SeparationInput<'_>, view: usize, texel: usize) -> f64 {
    let (l, _) = input.lights[view].incident(&input.positions[texel]);
    input.normals[texel].dot(&l)
}

/// Per texel: the low-percentile albedo (`None` without an observed, lit view).
fn albedos(input: &SeparationInput<'_>, params: &SeparationParams) -> Vec<Option<[f64; 3]>> {
    let nt = input.unfiltered.n_texels;
    let nv = input.unfiltered.n_views;
    (0..nt)
        .into_par_iter()
        .map(|t| {
            let mut r: [Vec<f64>; 3] = [Vec::new(), Vec::new(), Vec::new()];
            for v in 0..nv {
                let k = v * nt + t;
                if input.weight[k] <= 0.0
                    || !input.lit[k]
                    || cos_light(input, v, t) < params.min_cos
                {
                    continue;
                }
                let s = shading(input, v, t);
                let u = input.unfiltered.data[k];
                if s.iter().any(|&x| !(x > 0.0 && x.is_finite())) {
                    continue;
                }
                for c in 0..3 {
                    r[c].push(f64::from(u[c]) / s[c]);
                }
            }
            if r[0].is_empty() {
                return None;
            }
            Some([0, 1, 2].map(|c| quantile(&mut r[c], params.percentile).max(0.0)))
        })
        .collect()
}

/// Whether `(view, texel)` takes part in the split (observed and lit from the front).
fn splittable(input: &SeparationInput<'_>, k: usize, view: usize, texel: usize) -> bool {
    input.weight[k] > 0.0 && input.lit[k] && cos_light(input, view, texel) > 0.0
}

/// Light colour of each view, normalized to mean 1.
fn light_colours(lights: &[Light]) -> Result<Vec<[f64; 3]>, SeparationError> {
    lights
        .iter()
        .enumerate()
        .map(|(view, l)| {
            let i = l.intensity();
            if i.iter().any(|&x| !(x.is_finite() && x > 0.0)) {
                return Err(SeparationError::LightColour { view, intensity: i });
            }
            let m = (i[0] + i[1] + i[2]) / 3.0;
            Ok(i.map(|x| x / m))
        })
        .collect()
}

/// Angle in degrees between `a` and the grey axis.
fn angle_to_grey(a: &[f64; 3]) -> f64 {
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    if n <= 0.0 {
        return 0.0;
    }
    let c = ((a[0] + a[1] + a[2]) / (n * 3f64.sqrt())).clamp(-1.0, 1.0);
    c.acos().to_degrees()
}

/// Splits `x` into `md * b + ms * (1,1,1)` by least squares with `md, ms >= 0`; returns `md * b`.
fn dichromatic_body(x: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    let bb = b[0] * b[0] + b[1] * b[1] + b[2] * b[2];
    let bw = b[0] + b[1] + b[2];
    let ww = 3.0;
    let bx = b[0] * x[0] + b[1] * x[1] + b[2] * x[2];
    let wx = x[0] + x[1] + x[2];
    let det = bb * ww - bw * bw;
    let mut md = if det > 0.0 {
        (ww * bx - bw * wx) / det
    } else {
        0.0
    };
    let ms = if det > 0.0 {
        (bb * wx - bw * bx) / det
    } else {
        0.0
    };
    if ms < 0.0 {
        md = bx / bb;
    } else if md < 0.0 {
        md = 0.0;
    }
    let md = md.max(0.0);
    b.map(|c| md * c)
}

/// Separates the unfiltered observations of `input` by `method` (not [`Separation::Circular`],
/// which needs the filtered photographs and is the unwrapping's own output).
pub fn separate(
    input: &SeparationInput<'_>,
    method: Separation,
    params: &SeparationParams,
) -> Result<Separated, SeparationError> {
    check(params)?;
    let nt = input.unfiltered.n_texels;
    let nv = input.unfiltered.n_views;
    debug_assert_eq!(input.weight.len(), nt * nv);
    let colours = match method {
        Separation::Color => Some(light_colours(input.lights)?),
        _ => None,
    };
    let kd = albedos(input, params);
    let estimated_texels = kd.iter().filter(|k| k.is_some()).count();
    // Colour split: which texels are too close to the light's colour (in light-normalized
    // space the light is grey, and the albedo direction is the body colour).
    let ambiguous: Vec<bool> = match method {
        Separation::Color => kd
            .iter()
            .map(|k| k.is_some_and(|a| angle_to_grey(&a) < params.min_angle_deg))
            .collect(),
        _ => vec![false; nt],
    };
    let ambiguous_texels = ambiguous.iter().filter(|&&a| a).count();
    if method == Separation::Color && estimated_texels > 0 {
        let frac = ambiguous_texels as f64 / estimated_texels as f64;
        if frac > params.max_ambiguous_fraction {
            let mut angles: Vec<f64> = kd.iter().flatten().map(angle_to_grey).collect();
            let median = quantile(&mut angles, 0.5);
            return Err(SeparationError::ColoursTooClose {
                ambiguous: ambiguous_texels,
                total: estimated_texels,
                min_angle_deg: params.min_angle_deg,
                median_angle_deg: median,
            });
        }
    }
    let mut diffuse = input.unfiltered.clone();
    diffuse.data.par_iter_mut().enumerate().for_each(|(k, d)| {
        let v = k / nt;
        let t = k % nt;
        let Some(a) = kd[t] else { return };
        if !splittable(input, k, v, t) {
            return; // unobserved, or no direct light: all diffuse
        }
        let u = input.unfiltered.data[k].map(f64::from);
        let est = match (&colours, ambiguous[t]) {
            (Some(col), false) => {
                let c = col[v];
                let x = [u[0] / c[0], u[1] / c[1], u[2] / c[2]];
                let body = dichromatic_body(x, a);
                [body[0] * c[0], body[1] * c[1], body[2] * c[2]]
            }
            _ => {
                let s = shading(input, v, t);
                [a[0] * s[0], a[1] * s[1], a[2] * s[2]]
            }
        };
        // Specular only adds light: clamp it at zero, keep diffuse + specular = unfiltered.
        for c in 0..3 {
            let spec = (u[c] - est[c]).max(0.0);
            d[c] = (u[c] - spec) as f32;
        }
    });
    let mut specular = input.unfiltered.clone();
    specular
        .data
        .par_iter_mut()
        .zip(diffuse.data.par_iter())
        .for_each(|(s, d)| {
            for c in 0..3 {
                s[c] -= d[c];
            }
        });
    Ok(Separated {
        diffuse,
        specular,
        estimated_texels,
        ambiguous_texels,
    })
}

/// What [`correct_linear`] works on.
pub struct LinearInput<'a> {
    /// Weight per texel-view (0 = unobserved).
    pub weight: &'a [f32],
    /// Texel positions (object frame, as the fit uses them).
    pub positions: &'a [nalgebra::Point3<f64>],
    /// Texel normals.
    pub normals: &'a [nalgebra::Vector3<f64>],
    /// Camera of each view.
    pub cameras: &'a [wavetex_geometry::Camera],
    /// Which views were photographed through crossed linear polarizers (the others are left).
    pub linear_views: &'a [bool],
    /// The camera polarizer's transmission axis in the image, degrees from +x toward +y.
    pub analyzer_deg: f64,
}

/// The correction factor `1 + P cos 2 phi` of texel `t` in view `v` (1 where the texel faces
/// away from the camera).
pub fn linear_factor(input: &LinearInput<'_>, ior: f64, view: usize, texel: usize) -> f64 {
    let cam = &input.cameras[view];
    let n = input.normals[texel];
    let to_cam = (cam.center() - input.positions[texel]).normalize();
    if n.dot(&to_cam) <= 0.0 {
        return 1.0;
    }
    let a = input.analyzer_deg.to_radians();
    let axis = cam
        .world_to_camera
        .rotation
        .inverse_transform_vector(&nalgebra::Vector3::new(a.cos(), a.sin(), 0.0));
    let e = crate::polarization::emission(&n, &to_cam, &axis);
    let p = crate::polarization::diffuse_dop(ior, e.theta);
    crate::polarization::crossed(crate::polarization::Filter::Linear, p, e.cos_2phi)
        .map_or(1.0, |r| r.diffuse)
}

/// [`Separation::Linear`]'s correction (module doc): in every observed texel-view of a linear
/// view, the diffuse is divided by what the crossed analyzer passed of it, and the specular
/// takes the difference, so diffuse + specular is unchanged. `ior` 0 leaves everything.
pub fn correct_linear(
    input: &LinearInput<'_>,
    ior: f64,
    diffuse: &mut TexelViews,
    specular: &mut TexelViews,
) {
    if ior == 0.0 {
        return;
    }
    let nt = diffuse.n_texels;
    diffuse
        .data
        .par_iter_mut()
        .zip(specular.data.par_iter_mut())
        .enumerate()
        .for_each(|(k, (d, s))| {
            let (v, t) = (k / nt, k % nt);
            if input.weight[k] <= 0.0 || !input.linear_views[v] {
                return;
            }
            let f = linear_factor(input, ior, v, t) as f32;
            for c in 0..3 {
                let nd = d[c] / f;
                s[c] += d[c] - nd;
                d[c] = nd;
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    /// One texel at the origin facing +z, lit by directional lights at several elevations; the
    /// observation is `kd * cos + ks * lobe` with the lobe in one view.
    fn scene(kd: [f64; 3], light: [f64; 3]) -> (TexelViews, Vec<Light>) {
        let nv = 8;
        let mut tv = TexelViews::zeros(nv, 1);
        let mut lights = Vec::new();
        for v in 0..nv {
            let th = (10.0 + 8.0 * v as f64).to_radians();
            let dir = nalgebra::Unit::new_normalize(Vector3::new(th.sin(), 0.0, th.cos()));
            lights.push(Light::Directional {
                direction: dir,
                intensity: light,
            });
            let spec = if v == 2 { 0.5 } else { 0.0 };
            for c in 0..3 {
                tv.data[v][c] = (kd[c] * light[c] * th.cos() + spec * light[c]) as f32;
            }
        }
        (tv, lights)
    }

    fn run(
        kd: [f64; 3],
        light: [f64; 3],
        method: Separation,
    ) -> Result<Separated, SeparationError> {
        let (tv, lights) = scene(kd, light);
        let nv = tv.n_views;
        let weight = vec![1.0; nv];
        let lit = vec![true; nv];
        let pos = [Point3::origin()];
        let nrm = [Vector3::z()];
        separate(
            &SeparationInput {
                unfiltered: &tv,
                weight: &weight,
                lit: &lit,
                positions: &pos,
                normals: &nrm,
                lights: &lights,
            },
            method,
            &SeparationParams::default(),
        )
    }

    #[test]
    fn both_separations_recover_the_highlight_view() {
        let kd = [0.6, 0.3, 0.15];
        for m in [Separation::Multiview, Separation::Color] {
            let s = run(kd, [1.0, 0.9, 0.8], m).expect("separate");
            // View 2 has the highlight: nearly all of 0.5 * light goes to specular.
            let sp = s.specular.get(2, 0);
            assert!((sp[0] - 0.5).abs() < 0.03, "{m:?}: specular {sp:?}");
            assert!((sp[2] - 0.4).abs() < 0.03, "{m:?}: specular {sp:?}");
            // Other views: no specular, the diffuse is kd * light * cos.
            for v in [0, 5, 7] {
                let d = s.diffuse.get(v, 0);
                let sp = s.specular.get(v, 0);
                assert!(sp.iter().all(|&x| x.abs() < 0.02), "{m:?} view {v}: {sp:?}");
                let cos = (10.0 + 8.0 * v as f64).to_radians().cos();
                let want = (kd[0] * cos) as f32;
                assert!(
                    (d[0] - want).abs() < 0.01,
                    "{m:?} view {v}: {d:?}, want {want}"
                );
            }
        }
    }

    #[test]
    fn colour_refuses_a_grey_object_under_white_light() {
        let e = run([0.4, 0.4, 0.4], [1.0, 1.0, 1.0], Separation::Color).unwrap_err();
        match &e {
            SeparationError::ColoursTooClose {
                median_angle_deg, ..
            } => assert!(*median_angle_deg < 1.0, "{e}"),
            other => panic!("expected ColoursTooClose, got {other}"),
        }
        assert!(e.to_string().contains("degrees"), "{e}");
        // The same grey object under an orange light is still grey relative to the light.
        assert!(run([0.4, 0.4, 0.4], [1.0, 0.6, 0.3], Separation::Color).is_err());
        // Multiview has no such limit.
        assert!(run([0.4, 0.4, 0.4], [1.0, 1.0, 1.0], Separation::Multiview).is_ok());
    }

    #[test]
    fn colour_rejects_a_light_without_colour() {
        let e = run([0.6, 0.3, 0.1], [1.0, 0.0, 1.0], Separation::Color).unwrap_err();
        assert!(
            matches!(e, SeparationError::LightColour { view: 0, .. }),
            "{e}"
        );
    }

    #[test]
    fn names_parse() {
        for m in [
            Separation::Circular,
            Separation::Linear,
            Separation::Color,
            Separation::Multiview,
        ] {
            assert_eq!(m.name().parse::<Separation>(), Ok(m));
        }
        assert!("shibata".parse::<Separation>().is_err());
    }
}
