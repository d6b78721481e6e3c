//! Dumps what `wavetex eval` scores the input views against: per view, in capture order, the
//! object mask (`OUT/mask/NAME.png`, 8-bit gray, 255 = object pixel) and the reference image in
//! 8-bit sRGB (`OUT/ref/NAME.png`), plus `OUT/targets.json` listing the views in order.
//!
//! `cargo run --release -p wavetex --example eval_targets -- CAPTURE_DIR OUT_DIR`
//!
//! The masks come from [`wavetex::eval::capture_targets`]: the capture's `mask/NAME` file beside
//! each view's image folder when present, otherwise the centre-sample silhouette of the mesh.
//! `scripts/av1_curve.py` uses this dump for captures without mask files, so that its AV1 curve
//! is scored over exactly the pixels `eval` scores. Every file is written atomically.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use wavetex::eval::{capture_targets, image_rgb8};
use wavetex::io::{write_json_atomic, write_png_atomic, PngDepth};
use wavetex::Error;
use wavetex_capture::Capture;

/// A view name as a file name: anything but ASCII letters, digits, `-`, `_` and `.` becomes `_`.
fn file_stem(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect()
}

fn dump(capture_dir: &Path, out: &Path) -> Result<usize, Error> {
    let capture = Capture::open(capture_dir)?;
    let targets = capture_targets(&capture)?;
    for sub in ["mask", "ref"] {
        let d = out.join(sub);
        std::fs::create_dir_all(&d).map_err(|e| Error::io(&d, e))?;
    }
    let mut listing = Vec::with_capacity(targets.len());
    for (k, t) in targets.iter().enumerate() {
        // Names may repeat or sanitise to the same stem: prefix the view index.
        let file = format!("{k:05}_{}.png", file_stem(&t.name));
        let (w, h) = (t.camera.width, t.camera.height);
        let mask: Vec<u16> = t.mask.iter().map(|&m| if m { 255 } else { 0 }).collect();
        write_png_atomic(
            &out.join("mask").join(&file),
            w,
            h,
            1,
            PngDepth::Eight,
            &mask,
        )?;
        let rgb: Vec<u16> = image_rgb8(&t.image)
            .data
            .iter()
            .map(|&c| u16::from(c))
            .collect();
        write_png_atomic(&out.join("ref").join(&file), w, h, 3, PngDepth::Eight, &rgb)?;
        listing.push(serde_json::json!({
            "name": t.name,
            "file": file,
            "width": w,
            "height": h,
            "object_pixels": t.mask.iter().filter(|&&m| m).count(),
        }));
    }
    write_json_atomic(
        &out.join("targets.json"),
        &serde_json::json!({ "capture": capture_dir, "views": listing }),
    )?;
    Ok(targets.len())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() != 2 {
        eprintln!("usage: eval_targets CAPTURE_DIR OUT_DIR");
        return ExitCode::from(2);
    }
    let (capture_dir, out) = (PathBuf::from(&args[0]), PathBuf::from(&args[1]));
    match dump(&capture_dir, &out) {
        Ok(n) => {
            println!("{n} views -> {}", out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
