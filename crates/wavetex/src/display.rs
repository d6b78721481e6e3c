//! The residual in display (sRGB) units: what the coder's uniform quantizer should be uniform in.
//!
//! The residual is the photograph minus the reflection model, in linear radiance. wavetex is
//! judged, like every image codec, by its error in 8-bit sRGB, and a linear-radiance error `e`
//! at a texel of value `x` costs about `g'(x) e` sRGB codes, where `g` is the sRGB encoding: 12.92
//! in the dark, 0.46 at white. Coded in linear units with one quantizer step, the dark parts of
//! the object (shading fall-off, cast shadows, dark albedo) are under-coded and the bright ones
//! over-coded. Video codecs quantize gamma-encoded samples for this reason.
//!
//! [`ResidualDomain::Srgb`] codes instead, per texel-view,
//! `r' = g(m + r) - g(m)`, where `m` is the reflection model's own value at that texel-view
//! ([`reference_texels`]: the diffuse plus specular model under the captured condition, with its
//! cast shadows). The decoder computes the same `m` from the decoded mesh, atlas, parameters and
//! conditions (the encoder takes `m` from exactly those, never from the capture's unquantized
//! values) and inverts: `r = g^-1(g(m) + r') - m` ([`from_display`]). `g` is extended linearly
//! below zero ([`srgb_encode`]) so that every value has an inverse.
//!
//! Data flow: build: residual (linear) -> [`to_display`] -> fill, transform, code; decode: RESD ->
//! residual (display) -> [`from_display`] -> [`crate::Model::residual`] (linear, as before).

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use wavetex_geometry::{Atlas, Mesh};
use wavetex_reflectance::Parameters;
use wavetex_render::Condition;

use crate::model::{lit_mask, model_texels};
use crate::residual::TexelViews;

/// The units the residual is coded in (`META` key `residual_domain`; files without it are
/// `linear`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResidualDomain {
    /// Linear radiance, as the photographs are unwrapped (every file before `wavetex-model/5`).
    #[default]
    Linear,
    /// sRGB-encoded differences against the model's own value ([`to_display`]).
    Srgb,
}

impl ResidualDomain {
    /// Whether this is [`ResidualDomain::Linear`] (for `skip_serializing_if`).
    pub fn is_linear(&self) -> bool {
        *self == ResidualDomain::Linear
    }
}

impl std::fmt::Display for ResidualDomain {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ResidualDomain::Linear => "linear",
            ResidualDomain::Srgb => "srgb",
        })
    }
}

/// Where [`reference_texels`] takes the cast shadows from.
#[derive(Debug, Clone, Copy)]
pub enum Shadows<'a> {
    /// Shadow maps of this resolution, one per condition ([`lit_mask`]): the decoder's.
    Compute(u32),
    /// The tests already made for these conditions on this mesh and atlas, `[view * texels +
    /// texel]` (the build's cast-shadow stage, which gives the same values).
    Given(&'a [bool]),
}

/// Views whose reference values [`reference_texels`] computes at once (each holds a shadow map).
pub const REFERENCE_VIEWS_IN_FLIGHT: usize = 4;

const LINEAR_KNEE: f32 = 0.003_130_8;
const ENCODED_KNEE: f32 = 0.040_45;

/// The sRGB encoding of a linear value, extended linearly (slope 12.92) below zero and along the
/// same power curve above one: continuous, strictly increasing, defined everywhere.
pub fn srgb_encode(x: f32) -> f32 {
    if x <= LINEAR_KNEE {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// The inverse of [`srgb_encode`].
pub fn srgb_decode(y: f32) -> f32 {
    if y <= ENCODED_KNEE {
        y / 12.92
    } else {
        ((y + 0.055) / 1.055).powf(2.4)
    }
}

/// The model's value (diffuse plus specular, with cast shadows from a shadow map of
/// `shadow_resolution`) per texel for every condition, view-major: the reference point of the
/// display-domain residual. The same function on the same decoded parts gives the same values in
/// the encoder and the decoder.
pub fn reference_texels(
    mesh: &Mesh,
    atlas: &Atlas,
    params: &Parameters,
    conditions: &[Condition],
    shadows: Shadows<'_>,
) -> TexelViews {
    let nt = atlas.texel_count;
    let mut out = TexelViews::zeros(conditions.len(), nt);
    if nt == 0 {
        return out;
    }
    // A few views at a time, so that the shadow maps in flight stay bounded whatever the
    // thread count (the decoder's memory estimate counts them).
    if let Shadows::Given(lit) = shadows {
        assert_eq!(
            lit.len(),
            conditions.len() * nt,
            "one shadow test per texel-view"
        );
    }
    for (k, (chunk, rows)) in conditions
        .chunks(REFERENCE_VIEWS_IN_FLIGHT)
        .zip(out.data.chunks_mut(REFERENCE_VIEWS_IN_FLIGHT * nt))
        .enumerate()
    {
        let start = k * REFERENCE_VIEWS_IN_FLIGHT;
        chunk
            .par_iter()
            .zip(rows.par_chunks_mut(nt))
            .enumerate()
            .for_each(|(i, (cond, row))| {
                let (d, s) = match shadows {
                    Shadows::Compute(resolution) => {
                        let lit = lit_mask(mesh, atlas, &cond.light, resolution);
                        model_texels(atlas, params, cond, &lit)
                    }
                    Shadows::Given(lit) => {
                        let v = start + i;
                        model_texels(atlas, params, cond, &lit[v * nt..(v + 1) * nt])
                    }
                };
                for ((dst, a), b) in row.iter_mut().zip(&d).zip(&s) {
                    *dst = std::array::from_fn(|c| a[c] + b[c]);
                }
            });
    }
    out
}

/// `r <- g(m + p + r) - g(m + p)` per channel ([`srgb_encode`] as `g`), `reference` holding
/// `m`, `pedestal` `p` (>= 0: it caps the weight of the darkest texel-views, `g'(p)`, so that a
/// texel turning into its shadow does not make its view sequence spike); both of the same shape.
pub fn to_display(residual: &mut TexelViews, reference: &TexelViews, pedestal: f32) {
    residual
        .data
        .par_iter_mut()
        .zip(reference.data.par_iter())
        .for_each(|(r, m)| {
            for c in 0..3 {
                let base = m[c] + pedestal;
                r[c] = srgb_encode(base + r[c]) - srgb_encode(base);
            }
        });
}

/// The inverse of [`to_display`]: `r <- g^-1(g(m + p) + r) - (m + p)`.
pub fn from_display(residual: &mut TexelViews, reference: &TexelViews, pedestal: f32) {
    residual
        .data
        .par_iter_mut()
        .zip(reference.data.par_iter())
        .for_each(|(r, m)| {
            for c in 0..3 {
                let base = m[c] + pedestal;
                r[c] = srgb_decode(srgb_encode(base) + r[c]) - base;
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_extended_encoding_is_continuous_increasing_and_inverted() {
        let mut prev = f32::NEG_INFINITY;
        for i in -2000..=3000 {
            let x = i as f32 * 1e-3;
            let y = srgb_encode(x);
            assert!(y > prev, "not increasing at {x}");
            prev = y;
            let back = srgb_decode(y);
            assert!(
                (back - x).abs() <= 1e-6 + 1e-5 * x.abs(),
                "{x} -> {y} -> {back}"
            );
        }
        // Continuous at the knee, and the standard values.
        let below = srgb_encode(LINEAR_KNEE);
        let above = srgb_encode(LINEAR_KNEE * (1.0 + 1e-6));
        assert!((above - below).abs() < 1e-5, "{below} vs {above}");
        assert!((srgb_encode(1.0) - 1.0).abs() < 1e-6);
        assert!((srgb_encode(0.18) - 0.4614).abs() < 1e-3);
        assert_eq!(srgb_encode(-0.01), -0.1292);
    }

    #[test]
    fn display_round_trip_is_exact_to_rounding_and_weights_dark_texels_more() {
        let reference = TexelViews {
            n_views: 2,
            n_texels: 3,
            data: vec![
                [0.0, 0.001, 0.02],
                [0.2, 0.5, 1.0],
                [0.05, 0.0, 3.0],
                [0.7, 0.01, 0.3],
                [0.0; 3],
                [0.9, 0.9, 0.9],
            ],
        };
        let linear = TexelViews {
            n_views: 2,
            n_texels: 3,
            data: vec![
                [0.01, -0.0005, 0.003],
                [-0.05, 0.1, 0.2],
                [0.0, 0.4, -1.0],
                [0.01, 0.01, 0.01],
                [-0.01, 0.02, 0.0],
                [0.01, 0.01, 0.01],
            ],
        };
        let mut r = linear.clone();
        to_display(&mut r, &reference, 0.0);
        // The same linear error weighs more on a dark texel than on a bright one.
        assert!(
            r.data[3][1].abs() > 5.0 * r.data[5][1].abs(),
            "{:?}",
            r.data
        );
        from_display(&mut r, &reference, 0.0);
        for (a, b) in r.data.iter().zip(&linear.data) {
            for c in 0..3 {
                assert!(
                    (a[c] - b[c]).abs() <= 2e-6 + 1e-5 * b[c].abs(),
                    "{a:?} vs {b:?}"
                );
            }
        }
    }
}
