//! Round-trip figures: `cargo run --release -p wavetex-capture --example roundtrip -- DIR`.
//! Prints RMSE (8-bit sRGB units, object pixels from the masks) and texels per object pixel for
//! least squares vs bilinear, silhouette handling and three atlas densities.

use std::path::PathBuf;
use std::time::Instant;

use wavetex_capture::mask::object_masks;
use wavetex_capture::roundtrip::round_trip;
use wavetex_capture::unwrap::unwrap_with_atlas;
use wavetex_capture::{Capture, Silhouette, UnwrapMethod, UnwrapParams};
use wavetex_geometry::Atlas;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("../shared/fixtures/spot-36"));
    let t = Instant::now();
    let cap = Capture::open(&dir)?;
    println!("open: {:.3} s", t.elapsed().as_secs_f64());
    let only_default = std::env::args().any(|a| a == "--default");
    // (texels_per_pixel, forced patch size, method, silhouette, lambda)
    type Config = (f64, Option<u32>, UnwrapMethod, Silhouette, f32, usize);
    let d = UnwrapParams::default();
    let mut configs: Vec<Config> = vec![(
        d.atlas.texels_per_pixel,
        d.atlas.patch_size,
        d.method,
        d.silhouette,
        d.solve.lambda,
        d.solve.iterations,
    )];
    if !only_default {
        use Silhouette::*;
        use UnwrapMethod::*;
        configs.extend([
            (
                d.atlas.texels_per_pixel,
                None,
                LeastSquares,
                Exclude,
                0.05,
                8,
            ),
            (
                d.atlas.texels_per_pixel,
                None,
                LeastSquares,
                EstimateBackground,
                0.05,
                8,
            ),
            (d.atlas.texels_per_pixel, None, Bilinear, Exclude, 0.05, 8),
            (0.444, None, LeastSquares, Exclude, 0.05, 8),
            (0.444, None, LeastSquares, Exclude, 0.02, 16),
            (0.444, None, LeastSquares, Exclude, 0.005, 30),
            (0.444, None, LeastSquares, EstimateBackground, 0.02, 16),
            (0.444, None, Bilinear, Exclude, 0.05, 8),
            (0.25, None, LeastSquares, Exclude, 0.05, 8),
            (0.25, None, Bilinear, Exclude, 0.05, 8),
            (0.15, None, LeastSquares, Exclude, 0.05, 8),
            (0.55, None, LeastSquares, Exclude, 0.05, 8),
            (0.0, Some(4), LeastSquares, Exclude, 0.05, 8),
            (0.0, Some(4), Bilinear, Exclude, 0.05, 8),
        ]);
    }
    for (tpp, ps, method, sil, lambda, iters) in configs {
        let mut p = UnwrapParams::default();
        p.atlas.texels_per_pixel = tpp;
        p.atlas.patch_size = ps;
        p.method = method;
        p.silhouette = sil;
        p.solve.lambda = lambda;
        p.solve.iterations = iters;
        let t = Instant::now();
        let atlas = Atlas::build(&cap.mesh, &cap.cameras(), &p.atlas);
        let t_atlas = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let u = unwrap_with_atlas(&cap, atlas, &p).expect("unwrap");
        let dt = t.elapsed().as_secs_f64();
        let masks = object_masks(&cap)?;
        let rt = round_trip(&cap, &u, &masks).expect("round trip");
        let worst = rt.views.iter().map(|v| v.rmse_srgb8).fold(0.0, f64::max);
        println!(
            "tpp {tpp:4} patch {ps:?} {method:?} {sil:?} lambda {lambda} iters {iters}: texels {} texels/object px {:.2} rmse {:.3} (worst view {:.3}) observed {:.3} neg spec {:.4} atlas {t_atlas:.3} s unwrap {dt:.3} s",
            u.atlas.texel_count, rt.texels_per_object_pixel, rt.rmse_srgb8, worst,
            u.observed_fraction(), u.negative_specular_fraction()
        );
    }
    Ok(())
}
