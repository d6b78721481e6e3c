//! `--dump`: PNGs to look at, for a few views: the unwrapped diffuse and specular atlases laid out on
//! a sheet (patches in atlas order, packed in shelves; unobserved texels magenta, unused texels
//! black), the input unfiltered image and the re-rendering of the unwrapped unfiltered atlas.
//! Files are written atomically.

use std::path::{Path, PathBuf};

use crate::capture::Capture;
use crate::image::ImageRgb;
use crate::roundtrip::render_unfiltered;
use crate::unwrap::Unwrapped;
use crate::CaptureError;
use wavetex_geometry::TexelViews;

/// Where each patch sits on an atlas sheet.
#[derive(Debug, Clone, PartialEq)]
pub struct SheetLayout {
    /// Sheet width in texels.
    pub width: u32,
    /// Sheet height in texels.
    pub height: u32,
    /// Top-left corner of each patch.
    pub origins: Vec<(u32, u32)>,
}

/// Shelf-packs the atlas patches (in atlas order) onto a roughly square sheet, 1 texel apart.
pub fn sheet_layout(unwrapped: &Unwrapped) -> SheetLayout {
    let patches = &unwrapped.atlas.patches;
    let area: f64 = patches
        .iter()
        .map(|p| f64::from((p.size + 1) * (p.size + 1)))
        .sum();
    let max_side = patches.iter().map(|p| p.size + 1).max().unwrap_or(1);
    let width = (area.sqrt().ceil() as u32).max(max_side);
    let (mut x, mut y, mut shelf) = (0u32, 0u32, 0u32);
    let mut origins = Vec::with_capacity(patches.len());
    for p in patches {
        let s = p.size + 1;
        if x + s > width {
            x = 0;
            y += shelf;
            shelf = 0;
        }
        origins.push((x, y));
        x += s;
        shelf = shelf.max(s);
    }
    SheetLayout {
        width,
        height: (y + shelf).max(1),
        origins,
    }
}

/// Paints one view of `seq` on a sheet.
pub fn atlas_sheet(
    unwrapped: &Unwrapped,
    layout: &SheetLayout,
    seq: &TexelViews,
    view: usize,
) -> ImageRgb {
    let mut img = ImageRgb::new(layout.width, layout.height);
    for (p, &(ox, oy)) in unwrapped.atlas.patches.iter().zip(&layout.origins) {
        for j in 0..p.size {
            for i in 0..p.size {
                let t = p.first_texel + (j * p.size + i) as usize;
                let v = if !unwrapped.atlas.is_texel_used(t) {
                    [0.0; 3]
                } else if unwrapped.weight_at(view, t) > 0.0 {
                    seq.get(view, t)
                } else {
                    [1.0, 0.0, 1.0]
                };
                let k = (oy + j) as usize * layout.width as usize + (ox + i) as usize;
                if let Some(px) = img.data.get_mut(k) {
                    *px = v;
                }
            }
        }
    }
    img
}

/// Nearest-neighbour enlargement by the whole factor (at most 8) that brings the longer side to
/// at least 512 pixels, so that texel-sized detail is visible in an image viewer.
pub fn enlarge_for_viewing(img: &ImageRgb) -> ImageRgb {
    let side = img.width.max(img.height).max(1);
    let f = 512u32.div_ceil(side).clamp(1, 8);
    if f == 1 {
        return img.clone();
    }
    let mut out = ImageRgb::new(img.width * f, img.height * f);
    for y in 0..out.height {
        for x in 0..out.width {
            let src = (y / f) as usize * img.width as usize + (x / f) as usize;
            let dst = y as usize * out.width as usize + x as usize;
            out.data[dst] = img.data[src];
            out.valid[dst] = img.valid[src];
        }
    }
    out
}

/// Indices of the views to dump: up to `count`, spread evenly over the capture.
pub fn dump_views(n_views: usize, count: usize) -> Vec<usize> {
    let count = count.min(n_views);
    let mut v: Vec<usize> = (0..count).map(|k| k * n_views / count.max(1)).collect();
    v.dedup();
    v
}

/// Writes, for up to `count` views, `NAME_diffuse_atlas.png`, `NAME_specular_atlas.png` (absolute
/// value of the signed specular), `NAME_input.png` and `NAME_render.png` into `out` (created if
/// missing), enlarged for viewing ([`enlarge_for_viewing`]). Returns the paths written.
pub fn dump(
    capture: &Capture,
    unwrapped: &Unwrapped,
    out: &Path,
    count: usize,
) -> Result<Vec<PathBuf>, CaptureError> {
    std::fs::create_dir_all(out).map_err(|source| CaptureError::Io {
        path: out.to_path_buf(),
        cause: source,
    })?;
    let layout = sheet_layout(unwrapped);
    let mut abs_spec = unwrapped.specular.clone();
    for s in &mut abs_spec.data {
        *s = s.map(f32::abs);
    }
    let mut written = Vec::new();
    for v in dump_views(capture.views.len(), count) {
        let name: String = capture.views[v]
            .name
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        let files = [
            (
                "diffuse_atlas",
                atlas_sheet(unwrapped, &layout, &unwrapped.diffuse, v),
            ),
            (
                "specular_atlas",
                atlas_sheet(unwrapped, &layout, &abs_spec, v),
            ),
            ("input", capture.views[v].images()?.unfiltered.clone()),
            ("render", render_unfiltered(capture, unwrapped, v)?),
        ];
        for (what, img) in files {
            let path = out.join(format!("{name}_{what}.png"));
            enlarge_for_viewing(&img).write_png_srgb8(&path)?;
            written.push(path);
        }
    }
    Ok(written)
}
