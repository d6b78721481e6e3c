//! Diagnostic of issue #11: the texel-view data itself as a video, to tell the representation's
//! cost from the coder's. Builds a capture with the default options, takes the unwrapped
//! observations (diffuse + specular per texel-view, what the model plus the residual
//! reproduces), lays every atlas patch out on one sheet ([`wavetex::fitdump::sheet_layout`], one
//! texel per pixel, 1-texel black gutters) and writes one sheet per view:
//!
//! - `OUT/ref/NNNNN_NAME.png`: the observations, 8-bit; sRGB codes by default, linear codes
//!   (`value x 255`, the units of `eval`'s patch-space residual RMSE) with `--linear`;
//! - `OUT/mask/NNNNN_NAME.png`: 255 where the texel is observed in that view (weight > 0);
//! - `OUT/targets.json`: the views in order, the sheet size and the build's bytes.
//!
//! Unobserved texel-views and gutters are black. `python3 scripts/av1_curve.py --dump OUT` codes
//! the sheets as one AV1 video and scores them over the observed texel-views.
//!
//! `cargo run --release -p wavetex --example texel_video -- CAPTURE_DIR OUT_DIR [--linear]`

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use wavetex::fitdump::sheet_layout;
use wavetex::io::{linear_to_srgb8, write_json_atomic, write_png_atomic, PngDepth};
use wavetex::{build, BuildParams, Error, NoProgress};
use wavetex_capture::Capture;

/// Options of [`texel_video`].
#[derive(Debug, Clone, Default)]
struct Params {
    /// Linear 8-bit codes instead of sRGB.
    linear: bool,
    /// Build options (the atlas and the unwrap).
    build: BuildParams,
}

fn texel_video(capture_dir: &Path, out: &Path, p: &Params) -> Result<usize, Error> {
    let capture = Capture::open(capture_dir)?;
    let built = build(&capture, &p.build, &NoProgress)?;
    let atlas = &built.model.atlas;
    let enc = &built.encoder;
    let (nv, nt) = (enc.diffuse.n_views, enc.diffuse.n_texels);
    let sheet = sheet_layout(atlas);
    let (w, h) = (sheet.width as usize, sheet.height as usize);
    for sub in ["mask", "ref"] {
        let d = out.join(sub);
        std::fs::create_dir_all(&d).map_err(|e| Error::io(&d, e))?;
    }
    let code = |x: f32| -> u16 {
        if p.linear {
            (f64::from(x).clamp(0.0, 1.0) * 255.0).round() as u16
        } else {
            u16::from(linear_to_srgb8(x))
        }
    };
    let mut listing = Vec::with_capacity(nv);
    let mut observed_total = 0usize;
    for (v, view) in capture.views.iter().enumerate().take(nv) {
        let mut rgb = vec![0u16; w * h * 3];
        let mut mask = vec![0u16; w * h];
        let mut observed = 0usize;
        for (patch, &(ox, oy)) in atlas.patches.iter().zip(&sheet.origins) {
            let s = patch.size as usize;
            for j in 0..s {
                for i in 0..s {
                    let t = patch.first_texel + j * s + i;
                    let k = v * nt + t;
                    if !atlas.is_texel_used(t) || enc.weight.get(k).is_none_or(|&wt| wt <= 0.0) {
                        continue;
                    }
                    let (d, sp) = (enc.diffuse.data[k], enc.specular.data[k]);
                    let o = (oy as usize + j) * w + ox as usize + i;
                    for c in 0..3 {
                        rgb[o * 3 + c] = code(d[c] + sp[c]);
                    }
                    mask[o] = 255;
                    observed += 1;
                }
            }
        }
        observed_total += observed;
        let file = format!("{v:05}_{}.png", sanitise(&view.name));
        let (wu, hu) = (sheet.width, sheet.height);
        write_png_atomic(
            &out.join("ref").join(&file),
            wu,
            hu,
            3,
            PngDepth::Eight,
            &rgb,
        )?;
        write_png_atomic(
            &out.join("mask").join(&file),
            wu,
            hu,
            1,
            PngDepth::Eight,
            &mask,
        )?;
        listing.push(serde_json::json!({
            "name": view.name, "file": file, "width": wu, "height": hu,
            "object_pixels": observed,
        }));
    }
    write_json_atomic(
        &out.join("targets.json"),
        &serde_json::json!({
            "capture": capture_dir,
            "codes": if p.linear { "linear" } else { "srgb" },
            "texels": atlas.texel_count,
            "observed_texel_views": observed_total,
            "wtex_bytes": built.bytes.len(),
            "keep": p.build.keep,
            "views": listing,
        }),
    )?;
    Ok(nv)
}

/// A view name as a file name: anything but ASCII letters, digits, `-`, `_` and `.` becomes `_`.
fn sanitise(name: &str) -> String {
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

fn main() -> ExitCode {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut p = Params::default();
    if let Some(i) = args.iter().position(|a| a == "--linear") {
        args.remove(i);
        p.linear = true;
    }
    if args.len() != 2 {
        eprintln!("usage: texel_video CAPTURE_DIR OUT_DIR [--linear]");
        return ExitCode::from(2);
    }
    let (capture_dir, out) = (PathBuf::from(&args[0]), PathBuf::from(&args[1]));
    match texel_video(&capture_dir, &out, &p) {
        Ok(n) => {
            println!("{n} sheets -> {}", out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
