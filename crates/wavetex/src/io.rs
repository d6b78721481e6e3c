//! Output helpers shared by the pipeline: sRGB encoding, atomic writes of PNG, EXR, OBJ and JSON
//! files (through the workspace's one atomic writer, [`wavetex_codec::atomic`]).

use std::path::Path;

use wavetex_geometry::Mesh;

use crate::Error;

/// The sRGB transfer curve (linear to encoded, clamped to `[0, 1]`) and the 8-bit code of a
/// linear value: the capture crate's, so reading and writing agree exactly.
pub use wavetex_capture::image::{linear_to_srgb as srgb_encode, linear_to_srgb8};

/// Sample depth of a PNG written by [`write_png_atomic`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PngDepth {
    /// 8 bits per sample (codes 0..=255).
    Eight,
    /// 16 bits per sample (codes 0..=65535).
    Sixteen,
}

/// Writes `bytes` to `path` atomically ([`wavetex_codec::atomic::write_atomic`]: a
/// `.wavetex-tmp*` file beside it, fsync, rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    wavetex_codec::atomic::write_atomic(path, bytes).map_err(|e| Error::io(path, e))
}

/// Writes a PNG of `channels` (1, 3 or 4) interleaved code values per pixel.
pub fn write_png_atomic(
    path: &Path,
    width: u32,
    height: u32,
    channels: u8,
    depth: PngDepth,
    codes: &[u16],
) -> Result<(), Error> {
    use image::{ExtendedColorType, ImageEncoder};
    let color = match (channels, depth) {
        (1, PngDepth::Eight) => ExtendedColorType::L8,
        (3, PngDepth::Eight) => ExtendedColorType::Rgb8,
        (4, PngDepth::Eight) => ExtendedColorType::Rgba8,
        (1, PngDepth::Sixteen) => ExtendedColorType::L16,
        (3, PngDepth::Sixteen) => ExtendedColorType::Rgb16,
        (4, PngDepth::Sixteen) => ExtendedColorType::Rgba16,
        _ => {
            return Err(Error::invalid(
                path,
                "channels",
                format!("{channels} channels"),
            ))
        }
    };
    let raw: Vec<u8> = match depth {
        PngDepth::Eight => codes.iter().map(|&c| c.min(255) as u8).collect(),
        // The PNG encoder of `image` takes 16-bit samples in native byte order.
        PngDepth::Sixteen => codes.iter().flat_map(|c| c.to_ne_bytes()).collect(),
    };
    let mut buf = Vec::new();
    image::codecs::png::PngEncoder::new(&mut buf)
        .write_image(&raw, width, height, color)
        .map_err(|e| Error::encode(path, e.to_string()))?;
    write_atomic(path, &buf)
}

/// Writes a mesh as Wavefront OBJ (positions and triangles, 1-based indices).
pub fn write_obj_atomic(path: &Path, mesh: &Mesh) -> Result<(), Error> {
    let mut s = String::with_capacity(mesh.positions.len() * 40 + mesh.triangles.len() * 24);
    s.push_str("# written by wavetex\n");
    for p in &mesh.positions {
        s.push_str(&format!("v {:.9} {:.9} {:.9}\n", p.x, p.y, p.z));
    }
    for t in &mesh.triangles {
        s.push_str(&format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1));
    }
    write_atomic(path, s.as_bytes())
}

/// Writes pretty-printed JSON.
pub fn write_json_atomic<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), Error> {
    let text =
        serde_json::to_string_pretty(value).map_err(|e| Error::encode(path, e.to_string()))?;
    write_atomic(path, text.as_bytes())
}

/// Writes a rendered view as sRGB PNG with alpha (8 or 16 bits), or composited over black.
/// Colours are un-premultiplied so a viewer compositing the alpha sees the rendering.
pub fn write_rendered_png(
    path: &Path,
    img: &crate::Rendered,
    sixteen: bool,
    black: bool,
) -> Result<(), Error> {
    let top = if sixteen { 65535.0 } else { 255.0 };
    let channels = if black { 3 } else { 4 };
    let mut codes = Vec::with_capacity(img.rgb.len() * channels as usize);
    for (rgb, &a) in img.rgb.iter().zip(&img.alpha) {
        for &c in rgb {
            let lin = if black || a <= 0.0 { c } else { c / a };
            codes.push((srgb_encode(f64::from(lin).clamp(0.0, 1.0)) * top).round() as u16);
        }
        if !black {
            codes.push((f64::from(a).clamp(0.0, 1.0) * top).round() as u16);
        }
    }
    let depth = if sixteen {
        PngDepth::Sixteen
    } else {
        PngDepth::Eight
    };
    write_png_atomic(path, img.width, img.height, channels, depth, &codes)
}

/// Writes a rendered view as linear float OpenEXR (premultiplied RGBA, or RGB over black).
pub fn write_rendered_exr(path: &Path, img: &crate::Rendered, black: bool) -> Result<(), Error> {
    use image::{ExtendedColorType, ImageEncoder};
    let mut raw: Vec<u8> = Vec::with_capacity(img.rgb.len() * 16);
    for (rgb, &a) in img.rgb.iter().zip(&img.alpha) {
        for &c in rgb {
            raw.extend_from_slice(&c.to_ne_bytes());
        }
        if !black {
            raw.extend_from_slice(&a.to_ne_bytes());
        }
    }
    let color = if black {
        ExtendedColorType::Rgb32F
    } else {
        ExtendedColorType::Rgba32F
    };
    let mut buf = std::io::Cursor::new(Vec::new());
    image::codecs::openexr::OpenExrEncoder::new(&mut buf)
        .write_image(&raw, img.width, img.height, color)
        .map_err(|e| Error::encode(path, e.to_string()))?;
    write_atomic(path, &buf.into_inner())
}
