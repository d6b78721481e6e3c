//! Per-texel shading of a model: cast shadows ([`lit_mask`], a shadow-map test per texel) and
//! the reflection models ([`model_texels`]: Lambertian diffuse plus Torrance–Sparrow specular,
//! evaluated by [`wavetex_reflectance::shade_texels`]) for one condition.

use wavetex_geometry::{Atlas, Light, Mesh, ShadowMap, ShadowParams};
use wavetex_reflectance::{shade_texels, Parameters, ViewCondition};

use crate::interp::Condition;

/// Per texel of `atlas`: lit by `light` (shadow map of `resolution` squared, texel position
/// and normal tested against it) or in cast shadow.
pub fn lit_mask(mesh: &Mesh, atlas: &Atlas, light: &Light, resolution: u32) -> Vec<bool> {
    lit_mask_where(
        mesh,
        atlas,
        light,
        &ShadowParams {
            resolution,
            ..ShadowParams::default()
        },
        None,
    )
}

/// [`lit_mask`] with the shadow map's parameters, for the texels flagged in `texels` alone
/// (the others are `false`, as if in shadow); `None` tests every texel. The flagged entries are
/// those of [`lit_mask`] (with `shadow.cull_back_faces`, for a closed outward mesh: that option's
/// conditions, which hold where the light is outside the mesh's bounding sphere; otherwise the
/// back faces are drawn).
pub fn lit_mask_where(
    mesh: &Mesh,
    atlas: &Atlas,
    light: &Light,
    shadow: &ShadowParams,
    texels: Option<&[bool]>,
) -> Vec<bool> {
    let mut shadow = shadow.clone();
    if shadow.cull_back_faces {
        let (c, r) = mesh.bounding_sphere();
        shadow.cull_back_faces = match light {
            Light::Point { position, .. } => (position - c).norm() > r,
            Light::Directional { .. } => true,
        };
    }
    ShadowMap::lit_points(
        mesh,
        light,
        &shadow,
        atlas.texel_positions(),
        atlas.texel_normals(),
        texels,
    )
}

/// Diffuse and specular model radiance per texel of `atlas` for a condition, shaded with the
/// model's normals where it has them ([`Parameters::shading_normals`]); `lit` is the
/// texel's shadow test ([`lit_mask`], which keeps the mesh normals: shadows are geometry). All zeros when the lengths disagree (they agree when
/// `params` and `lit` belong to `atlas`).
pub fn model_texels(
    atlas: &Atlas,
    params: &Parameters,
    cond: &Condition,
    lit: &[bool],
) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let nt = atlas.texel_count;
    let mut d = vec![[0.0f32; 3]; nt];
    let mut s = vec![[0.0f32; 3]; nt];
    let vc = ViewCondition {
        camera_center: cond.camera_center,
        light: cond.light,
    };
    if shade_texels(
        atlas.texel_positions(),
        params.shading_normals(atlas.texel_normals()),
        params,
        &vc,
        lit,
        &mut d,
        &mut s,
    )
    .is_err()
    {
        d.iter_mut().chain(s.iter_mut()).for_each(|x| *x = [0.0; 3]);
    }
    (d, s)
}
