//! `fit_dump`: the parameter-map PNGs and `summary.json` on a small synthetic capture, and the
//! model-only figures on `../shared/fixtures/spot-36` (printed; run with `--nocapture`).

use std::path::Path;

use wavetex::fitdump::{fit_dump, sheet_layout, status_color, FitDumpParams, FitSummary};
use wavetex::synth::{synthesize, SynthParams};
use wavetex::{build, BuildParams, NoProgress};
use wavetex_capture::Capture;
use wavetex_reflectance::TexelStatus;

fn small_capture(dir: &Path) -> Capture {
    let mut p = SynthParams::default();
    p.rig.size = 40;
    p.views = 12;
    p.rings = 8;
    synthesize(dir, &p).expect("synthesize");
    Capture::open(dir).expect("open synthetic capture")
}

fn all_finite(s: &FitSummary) -> bool {
    let p = [&s.patch_rmse, &s.patch_rmse_fitted];
    p.iter().all(|r| {
        [
            r.diffuse_linear8,
            r.specular_linear8,
            r.total_linear8,
            r.diffuse_srgb8,
            r.specular_srgb8,
        ]
        .iter()
        .flatten()
        .all(|x| x.is_finite() && *x >= 0.0)
    }) && s.image_model_only.rmse8.is_finite()
        && s.image_model_only.psnr.is_finite()
}

#[test]
fn synthetic_capture_writes_the_four_maps_and_the_summary() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let cap_dir = tmp.path().join("cap");
    let cap = small_capture(&cap_dir);
    let out = tmp.path().join("dump");
    let params = FitDumpParams {
        build: BuildParams {
            keep: 100.0,
            shadow_resolution: 256,
            ..BuildParams::default()
        },
        scale: 3,
    };
    let s = fit_dump(&cap, &out, &params).expect("fit_dump");

    // The sheet size agrees with an independent layout of the same build's atlas.
    let built = build(&cap, &params.build, &NoProgress).expect("build");
    let sheet = sheet_layout(&built.model.atlas);
    assert_eq!((s.sheet.width, s.sheet.height), (sheet.width, sheet.height));
    assert_eq!(
        (s.width_px, s.height_px),
        (sheet.width * 3, sheet.height * 3)
    );
    // Every patch lies inside the sheet, no two patches overlap, and the 1-texel ring around
    // each patch holds no other patch's texel (the gutter).
    let atlas = &built.model.atlas;
    let w = sheet.width;
    let mut owner = vec![usize::MAX; (w * sheet.height) as usize];
    for (k, (p, &(x, y))) in atlas.patches.iter().zip(&sheet.origins).enumerate() {
        assert!(x >= 1 && y >= 1, "patch at ({x}, {y}) lacks its gutter");
        assert!(x + p.size < w && y + p.size < sheet.height);
        for j in y..y + p.size {
            for i in x..x + p.size {
                let c = &mut owner[(j * w + i) as usize];
                assert_eq!(*c, usize::MAX, "patches overlap at ({i}, {j})");
                *c = k;
            }
        }
    }
    for (k, (p, &(x, y))) in atlas.patches.iter().zip(&sheet.origins).enumerate() {
        for j in y - 1..=y + p.size {
            for i in x - 1..=x + p.size {
                let c = owner[(j * w + i) as usize];
                assert!(c == usize::MAX || c == k, "patch {c} in the gutter of {k}");
            }
        }
    }
    // Layout is deterministic.
    assert_eq!(sheet_layout(atlas), sheet);

    for name in ["kd.png", "ks.png", "sigma.png", "status.png"] {
        let path = out.join(name);
        assert!(path.is_file(), "{name} missing");
        let img = image::open(&path).expect("decode PNG");
        assert_eq!(
            (img.width(), img.height()),
            (s.width_px, s.height_px),
            "{name} size"
        );
    }
    let status = image::open(out.join("status.png"))
        .expect("decode")
        .to_rgb8();
    let fitted = status_color(TexelStatus::Fitted);
    let n_fitted_px = status.pixels().filter(|p| p.0 == fitted).count();
    assert!(n_fitted_px > 0, "no fitted-colour pixel in status.png");
    // Each fitted texel is a scale x scale square.
    assert_eq!(n_fitted_px, s.texels.fitted * 9);
    assert!(s.texels.fitted <= s.fit.fitted);
    assert_eq!(
        s.texels.fitted + s.texels.interpolated + s.texels.diffuse_only + s.texels.unobserved,
        s.texels.used
    );

    // K_d map: a used texel's pixel is the sRGB code of its fitted K_d.
    let kd = image::open(out.join("kd.png")).expect("decode").to_rgb8();
    let p0 = &atlas.patches[0];
    let (ox, oy) = sheet.origins[0];
    let t = p0.first_texel;
    assert!(
        atlas.is_texel_used(t),
        "texel (0,0) of a patch belongs to A"
    );
    let want = built.encoder.fitted.kd[t]
        .map(|x| (wavetex::io::srgb_encode(f64::from(x).clamp(0.0, 1.0)) * 255.0).round() as u8);
    assert_eq!(kd.get_pixel(ox * 3 + 1, oy * 3 + 1).0, want);

    let text = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    let v: serde_json::Value = serde_json::from_str(&text).expect("summary.json parses");
    assert_eq!(v["texels"]["fitted"].as_u64(), Some(s.texels.fitted as u64));
    assert!(v["patch_rmse"]["diffuse_linear8"].is_array());
    assert!(v["maps"]["ks_scale"].as_f64().is_some_and(|x| x > 0.0));
    assert!(all_finite(&s), "non-finite figure: {s:?}");
    assert!(s.maps.sigma_min <= s.maps.sigma_max);
}

#[test]
fn zero_scale_is_rejected() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let cap = small_capture(&tmp.path().join("cap"));
    let err = fit_dump(
        &cap,
        &tmp.path().join("dump"),
        &FitDumpParams {
            scale: 0,
            ..FitDumpParams::default()
        },
    )
    .expect_err("scale 0 must fail");
    assert!(err.to_string().contains("scale"), "{err}");
}

#[test]
fn spot36_figures() {
    let shared = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared"));
    let dir = shared.join("fixtures/spot-36");
    if !dir.is_dir() {
        eprintln!("skipping: ../shared not found");
        return;
    }
    let cap = Capture::open(&dir).expect("open spot-36");
    let tmp = tempfile::tempdir().expect("tempdir");
    let s = fit_dump(&cap, tmp.path(), &FitDumpParams::default()).expect("fit_dump spot-36");
    let r = &s.patch_rmse;
    println!("spot-36 fit dump (keep {}%, decoded parameters):", s.keep);
    println!(
        "  texels used {} fitted {} interpolated {} diffuse-only {} unobserved {}",
        s.texels.used,
        s.texels.fitted,
        s.texels.interpolated,
        s.texels.diffuse_only,
        s.texels.unobserved
    );
    println!(
        "  patch RMSE diffuse: linear8 {:.3}  srgb8 {:.3}",
        r.diffuse_linear8[3], r.diffuse_srgb8[3]
    );
    println!(
        "  patch RMSE specular: linear8 {:.3}  srgb8 {:.3}",
        r.specular_linear8[3], r.specular_srgb8[3]
    );
    println!("  patch RMSE total: linear8 {:.3}", r.total_linear8[3]);
    println!(
        "  fitted params: diffuse linear8 {:.3} specular linear8 {:.3}",
        s.patch_rmse_fitted.diffuse_linear8[3], s.patch_rmse_fitted.specular_linear8[3]
    );
    println!(
        "  model-only image vs input views: RMSE {:.3} (8-bit sRGB), PSNR {:.2} dB",
        s.image_model_only.rmse8, s.image_model_only.psnr
    );
    println!(
        "  ks scale {} (p99 {}), sigma {}..{}",
        s.maps.ks_scale, s.maps.ks_p99, s.maps.sigma_min, s.maps.sigma_max
    );
    assert!(all_finite(&s), "non-finite figure: {s:?}");
    assert!(s.texels.fitted > 0);
}
