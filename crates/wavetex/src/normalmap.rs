//! The model's shading normals: where they come from ([`NormalSource`]) and the build stage that
//! makes them ([`shading_normals`]).
//!
//! - [`NormalSource::Mesh`]: the capture mesh's interpolated normals (the paper's model); the
//!   file has no normal map.
//! - [`NormalSource::Photometric`]: per texel, estimated from the separated diffuse photographs
//!   jointly with `K_d` ([`wavetex_reflectance::estimate_normals`]).
//! - [`NormalSource::Auto`] (the default): the photometric estimate when it claims shape the mesh
//!   lacks and predicts views it was not fitted to better than the mesh normals, or predicts
//!   them much better however little it deviates ([`auto_choice`]: a mesh coarser than the
//!   object), else the mesh's normals.
//! - [`NormalSource::Baked`]: per texel, the normal of the closest point of a finer mesh of the
//!   same object in the capture's frame ([`bake_normals`]; the normal-map baking of every
//!   modelling tool): the mesh in the file stays light, the shading keeps the fine shape.
//!
//! Either of the last two is coded as a normal map (`NRML`, [`crate::surface::encode_normals_surface`])
//! and the build continues with the decoded normals, so the fit, the residual, rendering and
//! relighting all see what a decoder sees.

use std::path::PathBuf;

use nalgebra::Vector3;
use rayon::prelude::*;
use serde::Serialize;
use wavetex_geometry::{Atlas, ClosestPoint, Mesh};
use wavetex_reflectance::{
    estimate_normals, holdout_errors, HoldoutErrors, NormalInput, NormalParams, NormalReport,
};

use crate::surface::{decode_normals_surface, encode_normals_surface};
use crate::Error;

/// Where the model's shading normals come from.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum NormalSource {
    /// [`NormalSource::Photometric`] where [`auto_choice`] takes it, else [`NormalSource::Mesh`].
    #[default]
    Auto,
    /// The mesh's interpolated normals (the paper's model).
    Mesh,
    /// Estimated per texel from the separated diffuse photographs (photometric stereo with the
    /// known lights, the mesh normal as prior and fallback).
    Photometric,
    /// Baked from a finer mesh of the object, in the capture's frame (OBJ or PLY).
    Baked(PathBuf),
}

/// Settings of [`bake_normals`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BakeParams {
    /// A fine normal farther than this (degrees) from the texel's mesh normal is not taken (the
    /// closest point lies on another part of the object): the mesh normal stays.
    pub max_deviation_deg: f64,
    /// A closest point farther than this fraction of the mesh's bounding-sphere radius is not
    /// taken either.
    pub max_distance: f64,
    /// The bake is refused when the median distance exceeds this fraction of the radius: the
    /// fine mesh is not in the capture's frame.
    pub max_median_distance: f64,
}

impl Default for BakeParams {
    fn default() -> Self {
        BakeParams {
            max_deviation_deg: 60.0,
            max_distance: 0.05,
            max_median_distance: 0.02,
        }
    }
}

/// Figures of a normal stage.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct NormalsReport {
    /// The photometric estimate's report.
    pub estimate: Option<NormalReport>,
    /// Texels that took a baked normal.
    pub baked: usize,
    /// Texels that kept the mesh normal (too far, or facing too differently).
    pub kept_mesh: usize,
    /// Median distance from a texel to the fine mesh, relative to the bounding-sphere radius.
    pub median_distance: f64,
    /// Bytes of the normal map.
    pub bytes: usize,
    /// With [`NormalSource::Auto`]: what decided.
    #[serde(default)]
    pub auto: Option<AutoChoice>,
    /// The refinement from the highlights ([`crate::build::BuildParams::highlight_normals`]),
    /// when it ran; `bytes` is then the refined map's.
    #[serde(default)]
    pub highlights: Option<wavetex_reflectance::HighlightReport>,
}

/// The decision of [`NormalSource::Auto`] ([`auto_choice`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct AutoChoice {
    /// Median angle between the estimated and the mesh normals over the refined texels.
    pub deviation_median_deg: f64,
    /// The hold-out check (absent when no texel was refined).
    pub holdout: Option<HoldoutErrors>,
    /// Whether the estimate was taken.
    pub photometric: bool,
}

/// [`NormalSource::Auto`] considers the estimate only when its median deviation from the mesh
/// normals reaches this many degrees. Measured with `--normals photometric` (docs/RESULTS.md,
/// "Photometric normals across the lights' arc"): 0.06 to 0.75 on five captures rendered from
/// their own mesh and 1.10 on spot-36 with its mesh decimated to 3,000 triangles, where the
/// estimate made the files larger and the views worse; 1.43 and 1.54 with 2,000 and 1,498
/// triangles and 4.3 on a synthetic capture rendered from a surface 8x finer than its mesh,
/// where it made the views better.
pub const AUTO_MIN_DEVIATION_DEG: f64 = 1.25;

/// [`NormalSource::Auto`] also requires the estimate's hold-out error ([`holdout_errors`]) to be
/// below this fraction of the mesh normals'. Measured: 0.86 with 2,000 and 1,498 triangles,
/// 0.42 on the finer-surface capture; 0.94 with 3,000 triangles and 0.91 to 1.00 on the five
/// rendered from their own mesh.
pub const AUTO_MAX_RATIO: f64 = 0.9;

/// [`NormalSource::Auto`] takes the estimate whatever its deviation when its hold-out error is
/// below this fraction of the mesh normals': small corrections that predict unseen views much
/// better. Measured: 0.70 and 0.69 on two smooth objects whose decimated meshes are refined
/// (`--mesh-refine auto`; deviation 0.50 and 0.51 degrees), where the estimate made relit views
/// 0.2-0.36 better; the captures rendered from their own mesh are at 0.91 to 1.00.
pub const AUTO_STRONG_RATIO: f64 = 0.8;

/// Whether [`NormalSource::Auto`] takes the photometric estimate `report` (made from
/// `observations`): its median deviation from the mesh reaches [`AUTO_MIN_DEVIATION_DEG`] (on
/// an exact mesh, what the reflection model misses moves the estimate by a few tenths of a
/// degree), and the hold-out check (estimate from the even views, the odd views' diffuse
/// predicted) beats the mesh normals by [`AUTO_MAX_RATIO`]; or, whatever the deviation, the
/// hold-out check beats them by [`AUTO_STRONG_RATIO`]. The check runs whenever some texel was
/// refined (two more estimates).
pub fn auto_choice(
    observations: &NormalInput,
    params: &NormalParams,
    report: &NormalReport,
) -> Result<AutoChoice, Error> {
    let deviation = report.deviation_median_deg;
    if report.refined == 0 {
        return Ok(AutoChoice {
            deviation_median_deg: deviation,
            holdout: None,
            photometric: false,
        });
    }
    let holdout = holdout_errors(observations, params)?;
    let ratio = holdout.ratio();
    Ok(AutoChoice {
        deviation_median_deg: deviation,
        holdout: Some(holdout),
        photometric: holdout.texels > 0
            && (ratio < AUTO_STRONG_RATIO
                || (deviation >= AUTO_MIN_DEVIATION_DEG && ratio < AUTO_MAX_RATIO)),
    })
}

/// Per texel of `atlas`: the normal of the closest point of `fine`. Deterministic.
pub fn bake_normals(
    atlas: &Atlas,
    mesh: &Mesh,
    fine: &Mesh,
    params: &BakeParams,
) -> Result<(Vec<Vector3<f64>>, usize, f64), Error> {
    let grid = ClosestPoint::new(fine);
    let radius = mesh.bounding_sphere().1.max(1e-12);
    let cos_max = params.max_deviation_deg.to_radians().cos();
    let pos = atlas.texel_positions();
    let mesh_n = atlas.texel_normals();
    let hits: Vec<Option<(Vector3<f64>, f64)>> = (0..atlas.texel_count)
        .into_par_iter()
        .map(|t| {
            if !atlas.is_texel_used(t) {
                return None;
            }
            let h = grid.query(&pos[t])?;
            Some((fine.normal_at(h.triangle, h.bary), h.distance / radius))
        })
        .collect();
    let mut d: Vec<f64> = hits.iter().flatten().map(|h| h.1).collect();
    d.sort_by(f64::total_cmp);
    let median = d.get(d.len() / 2).copied().unwrap_or(0.0);
    if median > params.max_median_distance {
        return Err(Error::option(
            "normals",
            format!(
                "the fine mesh is far from the capture mesh (median distance {:.1}% of the \
                 object's radius, at most {:.1}% accepted): is it in the capture's frame?",
                median * 100.0,
                params.max_median_distance * 100.0
            ),
        ));
    }
    let mut baked = 0usize;
    let normals = hits
        .iter()
        .zip(mesh_n)
        .map(|(h, m)| match h {
            Some((n, dist)) if *dist <= params.max_distance && n.dot(m) >= cos_max => {
                baked += 1;
                *n
            }
            _ => *m,
        })
        .collect();
    Ok((normals, baked, median))
}

/// What [`shading_normals`] needs.
pub struct NormalStage<'a> {
    /// The source.
    pub source: &'a NormalSource,
    /// The decoded capture mesh.
    pub mesh: &'a Mesh,
    /// Its atlas.
    pub atlas: &'a Atlas,
    /// The observations, for [`NormalSource::Photometric`] and [`NormalSource::Auto`] (its
    /// normals are the atlas's).
    pub observations: NormalInput<'a>,
    /// Photometric estimate settings.
    pub estimate: &'a NormalParams,
    /// Baking settings.
    pub bake: &'a BakeParams,
    /// Surface-transform weights of the atlas.
    pub weights: &'a [f32],
    /// Quantizer step of the slopes.
    pub step: f32,
    /// The map's surface transform (grid bits, prediction).
    pub map: crate::surface::MapParams,
}

/// What [`shading_normals`] made.
#[derive(Debug, Clone, Default)]
pub struct StageNormals {
    /// The `NRML` section (`None` for [`NormalSource::Mesh`]).
    pub bytes: Option<Vec<u8>>,
    /// The decoded normals, one per texel (empty for [`NormalSource::Mesh`]).
    pub normals: Vec<Vector3<f64>>,
    /// Figures.
    pub report: Option<NormalsReport>,
}

/// The normal map's bytes and the decoded normals.
pub fn shading_normals(s: &NormalStage) -> Result<StageNormals, Error> {
    let mut auto = None;
    let (normals, estimate, baked, median) = match s.source {
        NormalSource::Mesh => return Ok(StageNormals::default()),
        NormalSource::Photometric | NormalSource::Auto => {
            let (est, report) = estimate_normals(&s.observations, s.estimate)?;
            if *s.source == NormalSource::Auto {
                let choice = auto_choice(&s.observations, s.estimate, &report)?;
                auto = Some(choice);
                if !choice.photometric {
                    return Ok(StageNormals {
                        report: Some(NormalsReport {
                            estimate: Some(report),
                            baked: 0,
                            kept_mesh: 0,
                            median_distance: 0.0,
                            bytes: 0,
                            auto,
                            highlights: None,
                        }),
                        ..StageNormals::default()
                    });
                }
            }
            let refined = report.refined;
            (est.normals, Some(report), refined, 0.0)
        }
        NormalSource::Baked(path) => {
            let fine = Mesh::load(path)?;
            let (n, baked, median) = bake_normals(s.atlas, s.mesh, &fine, s.bake)?;
            (n, None, baked, median)
        }
    };
    let bytes = encode_normals_surface(s.atlas, &normals, s.weights, s.step, &s.map)?;
    let decoded = decode_normals_surface(s.atlas, &bytes, s.weights)?;
    let used = (0..s.atlas.texel_count)
        .filter(|&t| s.atlas.is_texel_used(t))
        .count();
    let report = NormalsReport {
        estimate,
        baked: if matches!(s.source, NormalSource::Baked(_)) {
            baked
        } else {
            0
        },
        kept_mesh: used.saturating_sub(baked),
        median_distance: median,
        bytes: bytes.len(),
        auto,
        highlights: None,
    };
    Ok(StageNormals {
        bytes: Some(bytes),
        normals: decoded,
        report: Some(report),
    })
}
