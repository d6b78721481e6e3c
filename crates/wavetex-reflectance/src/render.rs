//! Model rendering in patch space: the predicted diffuse and specular value of every texel for
//! one view, and RMSE helpers to compare predictions with observations.

use nalgebra::{Point3, Vector3};
use serde::Serialize;

use crate::input::{FitError, FitInput, ViewCondition};
use crate::model::{lambert, specular_geom, ShadingGeometry};
use crate::params::Parameters;

fn invalid(field: &str, reason: String) -> FitError {
    FitError::InvalidInput {
        field: field.to_string(),
        reason,
    }
}

fn to_f32(x: [f64; 3]) -> [f32; 3] {
    let f = |v: f64| if v.is_finite() { v as f32 } else { 0.0 };
    [f(x[0]), f(x[1]), f(x[2])]
}

fn widen(x: &[f32; 3]) -> [f64; 3] {
    [x[0] as f64, x[1] as f64, x[2] as f64]
}

/// Predicted diffuse and specular radiance of every texel under `view`. `lit[t] = false` (cast
/// shadow) or a back-facing light gives zero for both; a texel facing away from the camera gets
/// zero specular. Outputs are always finite. Errors when the array lengths disagree.
pub fn shade_texels(
    positions: &[Point3<f64>],
    normals: &[Vector3<f64>],
    params: &Parameters,
    view: &ViewCondition,
    lit: &[bool],
    out_diffuse: &mut [[f32; 3]],
    out_specular: &mut [[f32; 3]],
) -> Result<(), FitError> {
    let n = positions.len();
    for (name, len) in [
        ("normals", normals.len()),
        ("params.kd", params.kd.len()),
        ("params.ks", params.ks.len()),
        ("params.sigma", params.sigma.len()),
        ("lit", lit.len()),
        ("out_diffuse", out_diffuse.len()),
        ("out_specular", out_specular.len()),
    ] {
        if len != n {
            return Err(invalid(
                name,
                format!("length {len} != positions length {n}"),
            ));
        }
    }
    for t in 0..n {
        let geo = if lit[t] {
            ShadingGeometry::at(&positions[t], &normals[t], &view.camera_center, &view.light)
        } else {
            None
        };
        let (d, s) = match geo {
            Some((g, e)) if g.cos_i > 0.0 => (
                lambert(widen(&params.kd[t]), e, g.cos_i),
                specular_geom(
                    params.lobe,
                    widen(&params.ks[t]),
                    params.sigma[t] as f64,
                    e,
                    &g,
                ),
            ),
            _ => ([0.0; 3], [0.0; 3]),
        };
        out_diffuse[t] = to_f32(d);
        out_specular[t] = to_f32(s);
    }
    Ok(())
}

/// Root-mean-square error per channel and over all channels (`[r, g, b, all]`) between
/// `predicted` and `observed`, over entries with `weight > 0` (unweighted mean). Non-finite
/// entries are skipped. All zeros when no entry counts.
pub fn rmse(
    predicted: &[[f32; 3]],
    observed: &[[f32; 3]],
    weight: &[f32],
) -> Result<[f64; 4], FitError> {
    if predicted.len() != observed.len() || weight.len() != observed.len() {
        return Err(invalid(
            "predicted/observed/weight",
            format!(
                "lengths {} / {} / {} differ",
                predicted.len(),
                observed.len(),
                weight.len()
            ),
        ));
    }
    let mut se = [0.0f64; 3];
    let mut count = 0usize;
    for ((p, o), w) in predicted.iter().zip(observed).zip(weight) {
        if w.is_nan() || *w <= 0.0 {
            continue;
        }
        let d = [
            p[0] as f64 - o[0] as f64,
            p[1] as f64 - o[1] as f64,
            p[2] as f64 - o[2] as f64,
        ];
        if !d.iter().all(|x| x.is_finite()) {
            continue;
        }
        for c in 0..3 {
            se[c] += d[c] * d[c];
        }
        count += 1;
    }
    if count == 0 {
        return Ok([0.0; 4]);
    }
    let c = count as f64;
    Ok([
        (se[0] / c).sqrt(),
        (se[1] / c).sqrt(),
        (se[2] / c).sqrt(),
        ((se[0] + se[1] + se[2]) / (3.0 * c)).sqrt(),
    ])
}

/// RMSE of the model-only reconstruction in patch space, per component; each entry is
/// `[r, g, b, all]` as in [`rmse`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ModelRmse {
    /// Predicted diffuse vs. `input.diffuse`.
    pub diffuse: [f64; 4],
    /// Predicted specular vs. `input.specular`.
    pub specular: [f64; 4],
    /// Predicted diffuse + specular vs. observed diffuse + specular.
    pub total: [f64; 4],
}

/// Renders every view of `input` from `params` (with `input.lit` as cast shadows) and compares
/// with the observations where `input.weight > 0`.
pub fn model_rmse(input: &FitInput, params: &Parameters) -> Result<ModelRmse, FitError> {
    input.validate()?;
    let n = input.n_texels();
    let m = input.diffuse.len();
    let mut pd = vec![[0.0f32; 3]; m];
    let mut ps = vec![[0.0f32; 3]; m];
    for (v, view) in input.views.iter().enumerate() {
        let r = v * n..(v + 1) * n;
        shade_texels(
            input.positions,
            input.normals,
            params,
            view,
            &input.lit[r.clone()],
            &mut pd[r.clone()],
            &mut ps[r],
        )?;
    }
    let sum = |a: &[[f32; 3]], b: &[[f32; 3]]| -> Vec<[f32; 3]> {
        a.iter()
            .zip(b)
            .map(|(x, y)| [x[0] + y[0], x[1] + y[1], x[2] + y[2]])
            .collect()
    };
    Ok(ModelRmse {
        diffuse: rmse(&pd, input.diffuse, input.weight)?,
        specular: rmse(&ps, input.specular, input.weight)?,
        total: rmse(
            &sum(&pd, &ps),
            &sum(input.diffuse, input.specular),
            input.weight,
        )?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::TexelStatus;
    use wavetex_geometry::Light;

    #[test]
    fn shadowed_and_back_facing_texels_are_dark() {
        let positions = [Point3::new(0.0, 0.0, 1.0); 3];
        let normals = [Vector3::z(), Vector3::z(), -Vector3::z()];
        let params = Parameters {
            kd: vec![[0.5; 3]; 3],
            ks: vec![[0.2; 3]; 3],
            sigma: vec![0.1; 3],
            status: vec![TexelStatus::Fitted; 3],
            normals: Vec::new(),
            lobe: Default::default(),
        };
        let view = ViewCondition {
            camera_center: Point3::new(0.0, 0.0, 4.0),
            light: Light::Point {
                position: Point3::new(0.0, 0.0, 3.0),
                intensity: [4.0; 3],
            },
        };
        let mut d = [[9.0f32; 3]; 3];
        let mut s = [[9.0f32; 3]; 3];
        shade_texels(
            &positions,
            &normals,
            &params,
            &view,
            &[true, false, true],
            &mut d,
            &mut s,
        )
        .unwrap();
        // Head-on: E = 4 / 2^2 = 1, cos_i = cos_r = 1, alpha = 0.
        assert!((d[0][0] - 0.5).abs() < 1e-6 && (s[0][0] - 0.2).abs() < 1e-6);
        assert_eq!((d[1], s[1]), ([0.0; 3], [0.0; 3]));
        assert_eq!((d[2], s[2]), ([0.0; 3], [0.0; 3]));
        assert!(shade_texels(
            &positions,
            &normals,
            &params,
            &view,
            &[true],
            &mut d,
            &mut s
        )
        .is_err());
    }
}
