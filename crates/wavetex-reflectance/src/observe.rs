//! Gathering one texel's usable observations across views (the transpose of the
//! `[view * n_texels + texel]` layout), with their shading geometry.

use crate::input::FitInput;
use crate::model::{unit, ShadingGeometry};
use crate::params::FitParams;

/// One usable observation of a texel: valid, finite, lit, not grazing.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Obs {
    pub g: ShadingGeometry,
    /// Irradiance per channel.
    pub e: [f64; 3],
    /// Diffuse component.
    pub d: [f64; 3],
    /// Specular component (signed).
    pub s: [f64; 3],
    /// Observation weight (> 0).
    pub w: f64,
    /// The view it was made in.
    pub view: usize,
}

/// Whether an observation enters the specular fit (not grazing, within the lobe's reach).
pub(crate) fn specular_usable(o: &Obs, p: &FitParams) -> bool {
    o.g.cos_r > p.min_cos_r_specular && o.g.alpha < p.max_alpha
}

/// Mean of the three channels (the "luminance" used for thresholds).
pub(crate) fn lum(x: &[f64; 3]) -> f64 {
    (x[0] + x[1] + x[2]) / 3.0
}

fn to_f64(x: &[f32; 3]) -> Option<[f64; 3]> {
    let y = [x[0] as f64, x[1] as f64, x[2] as f64];
    y.iter().all(|v| v.is_finite()).then_some(y)
}

/// Fills `out` with the usable observations of texel `t` in view order: weight > 0 and finite,
/// lit, finite data, `cos_i > min_cos_i` and `cos_r > min(min_cos_r, min_cos_r_specular)`.
/// The input must have been validated.
pub(crate) fn gather(input: &FitInput, t: usize, p: &FitParams, out: &mut Vec<Obs>) {
    out.clear();
    let n = input.n_texels();
    let pos = input.positions[t];
    if !pos.iter().all(|c| c.is_finite()) {
        return;
    }
    let Some(normal) = unit(&input.normals[t]) else {
        return;
    };
    let min_cos_r = p.min_cos_r.min(p.min_cos_r_specular);
    for (v, view) in input.views.iter().enumerate() {
        let idx = v * n + t;
        let w = input.weight[idx] as f64;
        if !(w > 0.0 && w.is_finite() && input.lit[idx]) {
            continue;
        }
        let (Some(d), Some(s)) = (to_f64(&input.diffuse[idx]), to_f64(&input.specular[idx])) else {
            continue;
        };
        let Some((g, e)) = ShadingGeometry::at(&pos, &normal, &view.camera_center, &view.light)
        else {
            continue;
        };
        let usable = g.cos_i > p.min_cos_i && g.cos_r > min_cos_r && e.iter().all(|x| *x >= 0.0);
        if !usable {
            continue;
        }
        out.push(Obs {
            g,
            e,
            d,
            s,
            w,
            view: v,
        });
    }
}
