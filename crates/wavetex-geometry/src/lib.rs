//! Geometry for wavetex: meshes, cameras, lights, rasterization, shadows and the triangle-patch atlas.

pub mod camera;
pub mod light;

pub use camera::Camera;
pub use light::Light;
