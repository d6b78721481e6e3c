//! How close the model's normals come to a finer mesh's: the normals of a default build, of one
//! with `--no-highlight-normals` and of the capture mesh, each against the normals baked from
//! the fine mesh (`--normals-from`) into the same atlas, over the texels the bake reached.
//!
//! `cargo run --release -p wavetex --example normals_vs_fine -- CAPTURE_DIR FINE_MESH [KEEP]`
//!
//! Prints the median and 90th percentile of the angle (degrees) over the fitted texels (their
//! specular fit was accepted: the ones the highlights refine) and over the others.

use nalgebra::Vector3;
use wavetex::build::NormalSource;
use wavetex::{build, BuildParams, NoProgress};
use wavetex_capture::Capture;
use wavetex_reflectance::TexelStatus;

fn angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b)).to_degrees()
}

fn pct(mut v: Vec<f64>, q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let cap = Capture::open(std::path::Path::new(&args[1])).expect("capture");
    let fine = std::path::PathBuf::from(&args[2]);
    let keep: f64 = args.get(3).map_or(1.0, |k| k.parse().expect("KEEP"));
    let mut base = BuildParams {
        keep,
        ..BuildParams::default()
    };
    // FILL_RINGS: the neighbours' rings of the highlight refinement (default 3).
    if let (Ok(v), Some(h)) = (std::env::var("FILL_RINGS"), base.highlight_normals.as_mut()) {
        h.fill_rings = v.parse().expect("FILL_RINGS");
    }
    let run = |p: &BuildParams| build(&cap, p, &NoProgress).expect("build");
    let baked = run(&BuildParams {
        normals: NormalSource::Baked(fine),
        ..base.clone()
    });
    let default = run(&base);
    let diffuse_only = run(&BuildParams {
        highlight_normals: None,
        ..base.clone()
    });
    let status = &default.encoder.fitted.status;
    let (baked, default, diffuse_only) = (baked.model, default.model, diffuse_only.model);
    let atlas = &default.atlas;
    let mesh_n = atlas.texel_normals();
    let truth = baked.params.shading_normals(baked.atlas.texel_normals());
    for (name, m) in [
        ("mesh", None),
        ("diffuse estimate", Some(&diffuse_only)),
        ("with highlights", Some(&default)),
    ] {
        let n = m.map_or(mesh_n, |m| {
            m.params.shading_normals(m.atlas.texel_normals())
        });
        let (mut fitted, mut other) = (Vec::new(), Vec::new());
        for t in 0..atlas.texel_count {
            if !atlas.is_texel_used(t) || status[t] == TexelStatus::Unobserved {
                continue;
            }
            let a = angle_deg(&n[t], &truth[t]);
            if status[t] == TexelStatus::Fitted {
                fitted.push(a);
            } else {
                other.push(a);
            }
        }
        println!(
            "{name:>18}: fitted texels ({}) median {:.2} p90 {:.2} deg; others ({}) median {:.2} p90 {:.2} deg",
            fitted.len(),
            pct(fitted.clone(), 0.5),
            pct(fitted, 0.9),
            other.len(),
            pct(other.clone(), 0.5),
            pct(other, 0.9)
        );
    }
}
