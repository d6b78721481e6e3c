//! Hold-out check of the photometric normal estimate ([`holdout_errors`]): estimated from the
//! even views, judged on the odd ones. An estimate that only follows what the reflection model
//! misses (a coat's fall-off, light between parts of the object) predicts the other views about
//! as well as the mesh normals do; one that recovers shape the mesh lacks predicts them better.

use rayon::prelude::*;
use serde::Serialize;

use crate::input::FitError;
use crate::model::unit;
use crate::normals::{
    estimate_normals_from, gather, NormalInput, NormalParams, NormalStatus, Views,
};

/// What [`holdout_errors`] measured.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, serde::Deserialize)]
pub struct HoldoutErrors {
    /// Weighted squared error of the odd views' diffuse predicted with the mesh normals.
    pub mesh: f64,
    /// The same with the normals estimated from the even views.
    pub estimate: f64,
    /// Texels compared (refined in both even-view estimates).
    pub texels: usize,
}

impl HoldoutErrors {
    /// `estimate / mesh` (1 when nothing was compared).
    pub fn ratio(&self) -> f64 {
        if self.mesh > 0.0 && self.texels > 0 {
            self.estimate / self.mesh
        } else {
            1.0
        }
    }
}

/// The hold-out check: normals and `K_d` estimated from the even views only
/// ([`crate::estimate_normals`] with `params`), and `K_d` for the mesh normals by the same
/// robust estimator with the normal pinned (an overwhelming prior); then the diffuse
/// observations of the odd views predicted with each, over the texels refined in both. The
/// errors are weighted squared differences of the channels. Deterministic for any thread count.
pub fn holdout_errors(
    input: &NormalInput,
    params: &NormalParams,
) -> Result<HoldoutErrors, FitError> {
    input.validate()?;
    let (est, _) = estimate_normals_from(input, Views::Even, params);
    let pinned = NormalParams {
        prior_weight: 1e9,
        smooth_weight: 0.0,
        ..*params
    };
    let (mesh_est, _) = estimate_normals_from(input, Views::Even, &pinned);
    let p = params;
    let per: Vec<Option<(f64, f64)>> = (0..input.n_texels())
        .into_par_iter()
        .map_init(Vec::new, |odd, t| {
            if est.status[t] != NormalStatus::Refined || mesh_est.status[t] != NormalStatus::Refined
            {
                return None;
            }
            let n0 = unit(&input.normals[t])?;
            gather(input, Views::Odd, t, &n0, p, odd);
            let err = |n: &nalgebra::Vector3<f64>, kd: &[f32; 3]| -> f64 {
                odd.iter()
                    .map(|o| {
                        let sh = o.shade(n, p.fresnel_ior).max(0.0);
                        (0..3)
                            .map(|c| (o.d[c] - f64::from(kd[c]) * o.e[c] * sh).powi(2))
                            .sum::<f64>()
                            * o.w
                    })
                    .sum()
            };
            Some((err(&n0, &mesh_est.kd[t]), err(&est.normals[t], &est.kd[t])))
        })
        .collect();
    let (mut mesh, mut estimate, mut texels) = (0.0, 0.0, 0usize);
    for (a, b) in per.into_iter().flatten() {
        mesh += a;
        estimate += b;
        texels += 1;
    }
    Ok(HoldoutErrors {
        mesh,
        estimate,
        texels,
    })
}
