//! Round-trip figures on `../shared/fixtures/spot-36` (skipped when `../shared` is absent):
//! unwrap the unfiltered images, render the atlas back into every view and compare over the
//! fixture masks (8-bit sRGB RMSE). Least squares must beat plain bilinear sampling and stay at
//! or below the floor measured when it was written at the default density (1.59 at 4.22 texels
//! per object pixel; the density is chosen by the model's rate-distortion), and the atlas must
//! meet the foundation issue's target: at most 2.5 within 3 texels per object pixel (measured
//! 2.40 at 2.96, density 0.444 with 16 conjugate-gradient steps; 2.25 at 2.92, density 0.42,
//! since the silhouette fit and the shape pairing).

use std::path::PathBuf;

use wavetex_capture::mask::object_masks;
use wavetex_capture::roundtrip::round_trip;
use wavetex_capture::{unwrap, Capture, UnwrapMethod, UnwrapParams};

#[test]
fn spot36_round_trip_figures() {
    let dir = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/fixtures/spot-36"
    ));
    if !dir.is_dir() {
        eprintln!("skipping: ../shared not found");
        return;
    }
    let cap = Capture::open(&dir).unwrap();
    let ls = unwrap(&cap, &UnwrapParams::default()).expect("unwrap");
    let masks = object_masks(&cap).unwrap();
    assert!(dir.join("mask/000.png").is_file());
    let rt_ls = round_trip(&cap, &ls, &masks).expect("round trip");
    let bl = unwrap(
        &cap,
        &UnwrapParams {
            method: UnwrapMethod::Bilinear,
            ..UnwrapParams::default()
        },
    )
    .expect("unwrap");
    let rt_bl = round_trip(&cap, &bl, &masks).expect("round trip");
    println!(
        "spot-36 round trip: least squares {:.3}, bilinear {:.3} (8-bit sRGB RMSE), {:.2} texels per object pixel, observed {:.3}, negative specular {:.4}",
        rt_ls.rmse_srgb8,
        rt_bl.rmse_srgb8,
        rt_ls.texels_per_object_pixel,
        ls.observed_fraction(),
        ls.negative_specular_fraction()
    );
    assert_eq!(rt_ls.views.len(), 36);
    assert!(rt_ls.rmse_srgb8 < rt_bl.rmse_srgb8);
    assert!(
        rt_ls.rmse_srgb8 <= 1.7,
        "round trip regressed: {}",
        rt_ls.rmse_srgb8
    );
    // Within the budget of 3 texels per object pixel.
    let mut budget = UnwrapParams::default();
    // (0.444 before the shape pairing, which takes about 3% more texels at a given density:
    // 3.05 texels per object pixel at 0.43.)
    budget.atlas.texels_per_pixel = 0.42;
    budget.solve.iterations = 16;
    budget.solve.lambda = 0.02;
    let lb = unwrap(&cap, &budget).expect("unwrap");
    let rt_b = round_trip(&cap, &lb, &object_masks(&cap).unwrap()).expect("round trip");
    println!(
        "spot-36 round trip at density 0.42, 16 steps: least squares {:.3}, {:.2} texels per object pixel",
        rt_b.rmse_srgb8, rt_b.texels_per_object_pixel
    );
    assert!(
        rt_b.texels_per_object_pixel <= 3.0,
        "{}",
        rt_b.texels_per_object_pixel
    );
    assert!(
        rt_b.rmse_srgb8 <= 2.5,
        "round trip above the issue's target: {}",
        rt_b.rmse_srgb8
    );
    let f = ls.observed_fraction();
    assert!(f > 0.3 && f < 0.6, "observed fraction {f}");
}
