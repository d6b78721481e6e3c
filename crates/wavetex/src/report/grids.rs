//! Figure grids: Figure 10 (model only | Wavelet-Texture | input) and Figure 12 (one view across
//! the keep ratios), as labelled RGB images.
//!
//! Images are upscaled with nearest-neighbour by an integer factor so that the larger side of
//! the largest image reaches at least [`MIN_DISPLAY`] pixels (a 128 px view becomes 256 px).
//! Labels are drawn with the embedded font through plotters' bitmap backend.

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::font::{ensure_font, FAMILY};
use super::metrics::try_rmse8;
use super::plots::format_bytes;
use super::{EvalPoint, ReportError, Rgb8Image, ViewImages};

/// Smallest displayed size (pixels of the larger side) that upscaling aims for.
pub(crate) const MIN_DISPLAY: u32 = 256;
/// Largest upscale factor.
const MAX_FACTOR: u32 = 8;
/// Largest figure, in pixels.
const MAX_PIXELS: u64 = 64 * 1024 * 1024;
/// Most cells per row in Figure 12.
const MAX_COLUMNS: usize = 4;

const PAD: u32 = 12;
const TITLE_H: u32 = 40;
const LABEL_H: u32 = 30;
const BACKGROUND: [u8; 3] = [255, 255, 255];

/// File-name stems for the views: ASCII alphanumerics, `-` and `_` kept, anything else `_`,
/// at most 48 characters, made unique by a numeric suffix.
pub(crate) fn unique_names<'a>(names: impl Iterator<Item = &'a str>) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for (i, name) in names.enumerate() {
        let mut stem: String = name
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .take(48)
            .collect();
        if stem.is_empty() {
            stem = format!("view{i}");
        }
        let base = stem.clone();
        let mut k = 2;
        while out.contains(&stem) {
            stem = format!("{base}_{k}");
            k += 1;
        }
        out.push(stem);
    }
    out
}

/// A labelled cell of a grid.
struct Cell<'a> {
    label: String,
    image: &'a Rgb8Image,
}

/// Factor on the absolute differences of the difference panels.
pub(crate) const DIFFERENCE_GAIN: u32 = 4;

/// `", RMSE x.xx"` of `image` against the view's input over its mask (nothing when the sizes
/// or the mask do not fit: the panel then shows its image alone).
fn rmse_label(view: &ViewImages, image: &Rgb8Image) -> String {
    let mask = (!view.mask.is_empty()).then_some(view.mask.as_slice());
    try_rmse8(image, &view.input, mask)
        .map(|r| format!(", RMSE {r:.2}"))
        .unwrap_or_default()
}

/// `|a - b| x gain` per channel, clamped at 255; black outside the mask. `None` when the sizes
/// differ.
fn difference(a: &Rgb8Image, b: &Rgb8Image, mask: &[bool]) -> Option<Rgb8Image> {
    if (a.width, a.height) != (b.width, b.height) || a.data.len() != b.data.len() {
        return None;
    }
    let n = a.width as usize * a.height as usize;
    let use_mask = mask.len() == n;
    let data = a
        .data
        .iter()
        .zip(&b.data)
        .enumerate()
        .map(|(k, (&x, &y))| {
            if use_mask && !mask[k / 3] {
                0
            } else {
                (u32::from(x.abs_diff(y)) * DIFFERENCE_GAIN).min(255) as u8
            }
        })
        .collect();
    Some(Rgb8Image {
        width: a.width,
        height: a.height,
        data,
    })
}

/// Figure 10 for one view: reflection model only | Wavelet-Texture | input | the difference of
/// Wavelet-Texture and the input (x [`DIFFERENCE_GAIN`]), each rendering labelled with its RMSE
/// against the input over the object pixels.
pub(crate) fn fig10(view: &ViewImages, index: usize) -> Result<Rgb8Image, ReportError> {
    let diff = difference(&view.wavelet_texture, &view.input, &view.mask);
    let mut cells = vec![
        Cell {
            label: format!(
                "reflection model only{}",
                rmse_label(view, &view.model_only)
            ),
            image: &view.model_only,
        },
        Cell {
            label: format!("Wavelet-Texture{}", rmse_label(view, &view.wavelet_texture)),
            image: &view.wavelet_texture,
        },
        Cell {
            label: "input".into(),
            image: &view.input,
        },
    ];
    if let Some(d) = &diff {
        cells.push(Cell {
            label: format!("|difference| x {DIFFERENCE_GAIN}"),
            image: d,
        });
    }
    let title = format!("{} (Figure 10)", shorten(&view.name));
    let columns = cells.len();
    compose(&format!("views[{index}] fig10"), &title, &cells, columns)
}

/// Figure 12 for one view: the renderings per keep ratio, labelled with keep % and the file
/// bytes of the matching point, then the input for comparison.
pub(crate) fn fig12(
    view: &ViewImages,
    index: usize,
    points: &[EvalPoint],
) -> Result<Rgb8Image, ReportError> {
    let mut cells: Vec<Cell> = view
        .per_keep
        .iter()
        .map(|(keep, image)| {
            let bytes = points
                .iter()
                .find(|p| (p.keep - keep).abs() <= 1e-9 * keep.abs().max(1.0))
                .map(|p| format!(", {}", format_bytes(&(p.bytes as f64))))
                .unwrap_or_default();
            Cell {
                label: format!("keep {keep}%{bytes}{}", rmse_label(view, image)),
                image,
            }
        })
        .collect();
    cells.push(Cell {
        label: "input".into(),
        image: &view.input,
    });
    let columns = cells.len().min(MAX_COLUMNS);
    let title = format!("{} across keep ratios (Figure 12)", shorten(&view.name));
    compose(&format!("views[{index}] fig12"), &title, &cells, columns)
}

fn shorten(name: &str) -> String {
    const MAX: usize = 60;
    if name.chars().count() <= MAX {
        name.to_string()
    } else {
        let mut s: String = name.chars().take(MAX - 1).collect();
        s.push('…');
        s
    }
}

/// Lays `cells` out in rows of `columns`, each cell the size of the largest image times the
/// upscale factor, with its label above it and `title` on top.
fn compose(
    what: &str,
    title: &str,
    cells: &[Cell],
    columns: usize,
) -> Result<Rgb8Image, ReportError> {
    for (i, c) in cells.iter().enumerate() {
        c.image
            .validate(&format!("{what} image {i} ({})", c.label))?;
        if c.image.width == 0 || c.image.height == 0 {
            return Err(ReportError::InvalidInput {
                what: format!("{what} image {i} ({})", c.label),
                message: "image is empty".into(),
            });
        }
    }
    let max_w = cells.iter().map(|c| c.image.width).max().unwrap_or(1);
    let max_h = cells.iter().map(|c| c.image.height).max().unwrap_or(1);
    let factor = MIN_DISPLAY.div_ceil(max_w.max(max_h)).clamp(1, MAX_FACTOR);
    let columns = columns.max(1);
    let rows = cells.len().div_ceil(columns).max(1);
    let cell_w = u64::from(max_w) * u64::from(factor);
    let cell_h = u64::from(max_h) * u64::from(factor);
    // Wide enough for the labels even when images are small.
    let slot_w = cell_w.max(200);
    let width = columns as u64 * (slot_w + u64::from(PAD)) + u64::from(PAD);
    let height = u64::from(TITLE_H)
        + rows as u64 * (u64::from(LABEL_H) + cell_h + u64::from(PAD))
        + u64::from(PAD);
    let pixels = width * height;
    if pixels > MAX_PIXELS || width > u64::from(u32::MAX) || height > u64::from(u32::MAX) {
        return Err(ReportError::Limit {
            what: what.to_string(),
            pixels,
            limit: MAX_PIXELS,
        });
    }
    let (width, height) = (width as u32, height as u32);
    let mut out = Rgb8Image::filled(width, height, BACKGROUND);
    let mut labels = Vec::with_capacity(cells.len());
    for (i, c) in cells.iter().enumerate() {
        let (col, row) = ((i % columns) as u32, (i / columns) as u32);
        let slot_x = PAD + col * (slot_w as u32 + PAD);
        let slot_y = TITLE_H + row * (LABEL_H + cell_h as u32 + PAD);
        let img_w = c.image.width * factor;
        let img_h = c.image.height * factor;
        let x = slot_x + (slot_w as u32 - img_w) / 2;
        let y = slot_y + LABEL_H + (cell_h as u32 - img_h) / 2;
        blit_scaled(&mut out, c.image, factor, x, y);
        labels.push((
            c.label.as_str(),
            (slot_x + slot_w as u32 / 2) as i32,
            (slot_y + 6) as i32,
        ));
    }
    draw_text(&mut out, title, &labels).map_err(|e| ReportError::Plot {
        what: format!("{what} labels: {e}"),
    })?;
    Ok(out)
}

/// Copies `src` into `dst` at (`x`, `y`), each source pixel a `factor` x `factor` block.
/// The caller guarantees the scaled image fits.
fn blit_scaled(dst: &mut Rgb8Image, src: &Rgb8Image, factor: u32, x: u32, y: u32) {
    let dst_w = dst.width as usize;
    let f = factor as usize;
    for sy in 0..src.height as usize {
        let src_row = &src.data[sy * src.width as usize * 3..(sy + 1) * src.width as usize * 3];
        for dy in 0..f {
            let row = y as usize + sy * f + dy;
            let start = (row * dst_w + x as usize) * 3;
            let dst_row = &mut dst.data[start..start + src.width as usize * f * 3];
            for (px, out) in src_row.chunks_exact(3).zip(dst_row.chunks_exact_mut(3 * f)) {
                for o in out.chunks_exact_mut(3) {
                    o.copy_from_slice(px);
                }
            }
        }
    }
}

/// Draws the title (top left) and the cell labels (centred at the given points) onto `img`.
fn draw_text(img: &mut Rgb8Image, title: &str, labels: &[(&str, i32, i32)]) -> Result<(), String> {
    ensure_font().map_err(|e| e.to_string())?;
    let (w, h) = (img.width, img.height);
    let root = BitMapBackend::with_buffer(&mut img.data, (w, h)).into_drawing_area();
    let title_style = TextStyle::from((FAMILY, 22).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Top));
    root.draw(&Text::new(title, (PAD as i32, 10), title_style))
        .map_err(|e| e.to_string())?;
    let label_style = TextStyle::from((FAMILY, 17).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Center, VPos::Top));
    for &(label, x, y) in labels {
        root.draw(&Text::new(label, (x, y), label_style.clone()))
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())?;
    Ok(())
}
