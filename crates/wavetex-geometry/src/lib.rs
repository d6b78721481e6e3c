//! Geometry for wavetex: meshes, cameras, lights, rasterization, shadows and the triangle-patch
//! atlas.
//!
//! Data flow: a [`Mesh`] (loaded from OBJ/PLY) and per-view [`Camera`]s go into [`rasterize`],
//! which yields a [`Raster`] (triangle id, perspective-correct barycentrics and depth per
//! sub-sample). [`Atlas::build`] sizes one square patch per pair of edge-adjacent triangles from
//! the rasters' footprints and gives every texel a 3-D point and normal; [`SampleMatrix`] is the
//! sparse linear map from atlas texel values to a view's pixels (re-rendering and least-squares
//! unwrapping). [`ShadowMap`] answers whether a surface point is lit by a [`Light`].

pub mod atlas;
pub mod camera;
pub mod closest;
pub mod error;
mod fastmath;
pub mod light;
pub mod mesh;
pub mod msaa;
pub mod raster;
pub mod sampling;
pub mod shadow;
pub mod subdivide;
pub mod texels;

pub use atlas::{
    Atlas, AtlasLayout, AtlasParams, Pairing, Patch, PatchLayout, TexelGraph, TriangleClasses,
};
pub use camera::Camera;
pub use closest::{closest_on_triangle, ClosestPoint, Hit};
pub use error::{CameraError, GeometryError};
pub use light::Light;
pub use mesh::Mesh;
pub use msaa::{rasterize_visibility, VisibilityBuffer, VISIBILITY_BYTES_PER_SAMPLE};
pub use raster::{
    coverage_counts, is_visible, is_visible_with, rasterize, rasterize_depth, Raster, RasterParams,
    RasterStrips, Sample, RASTER_BYTES_PER_SAMPLE,
};
pub use sampling::{
    bilinear_gather, rendered_texels, texels_to_pixels, visible_texels, SampleMatrix,
};
pub use shadow::{ShadowMap, ShadowParams};
pub use subdivide::{refine_pn, RefineParams, MAX_REFINE_LEVELS};
pub use texels::TexelViews;
