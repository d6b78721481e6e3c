//! Round trips of every coder (property tests with modest case counts) and measured rates.

mod common;

use proptest::prelude::*;
use wavetex_codec::coeff::{CoeffCoder, CoeffParams};
use wavetex_codec::image::{ImageCodec, ImageParams};
use wavetex_codec::quant::Quantizer;
use wavetex_codec::rc::{Context, Decoder, Encoder, ExpGolomb};

fn shape_strategy() -> impl Strategy<Value = Vec<usize>> {
    prop::collection::vec(1usize..6, 1..4)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn rc_round_trip(bits in prop::collection::vec((0usize..4, any::<bool>(), 0u32..100_000), 0..400)) {
        let mut enc = Encoder::new();
        let mut ctx = [Context::new(); 4];
        let mut eg = ExpGolomb::default();
        for &(c, b, v) in &bits {
            enc.bit(&mut ctx[c], b);
            eg.encode(&mut enc, v);
        }
        let data = enc.finish();
        let mut dec = Decoder::new(&data);
        let mut ctx = [Context::new(); 4];
        let mut eg = ExpGolomb::default();
        for &(c, b, v) in &bits {
            prop_assert_eq!(dec.bit(&mut ctx[c]), b);
            prop_assert_eq!(eg.decode(&mut dec), Some(v));
        }
        prop_assert!(dec.exact_end());
    }

    #[test]
    fn coeff_round_trip(
        shape in shape_strategy(),
        seed in any::<u64>(),
        n_blocks in 0usize..6,
        density in 0.0f64..1.0,
        masked in any::<bool>(),
    ) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let bl: usize = shape.iter().product();
        let bands: Vec<u8> = (0..bl).map(|_| rng.random_range(0..5u8)).collect();
        let coder = CoeffCoder::new(&shape, &bands).unwrap();
        let mask: Vec<bool> = (0..n_blocks * bl).map(|_| masked && rng.random_bool(0.3)).collect();
        let q: Vec<i32> = (0..n_blocks * bl)
            .map(|i| {
                if mask[i] || !rng.random_bool(density) {
                    0
                } else {
                    let m = if rng.random_bool(0.1) { rng.random_range(1..1_000_000) } else { rng.random_range(1..4) };
                    if rng.random_bool(0.5) { -m } else { m }
                }
            })
            .collect();
        let m = if masked { Some(mask.as_slice()) } else { None };
        let data = coder.encode_masked(&q, m).unwrap();
        let back = coder.decode_masked(&data, n_blocks, m).unwrap();
        prop_assert_eq!(back, q);
    }

    #[test]
    fn image_round_trip_within_quantisation(seed in any::<u64>(), step in 0.001f32..0.5, wav in 1usize..4) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let params = ImageParams { wavelet: format!("db{wav}"), block_shape: vec![8, 8], levels: vec![2, 3], channels: 3 };
        let codec = ImageCodec::new(&params).unwrap();
        let n_blocks = 5;
        let vals: Vec<f32> = (0..n_blocks * 3 * 64).map(|i| ((i % 64) as f32 * 0.01).sin() + rng.random_range(-0.2..0.2f32)).collect();
        let steps = [step, step * 2.0, step * 0.5];
        let data = codec.encode(&vals, &steps).unwrap();
        let back = codec.decode(&data, n_blocks).unwrap();
        prop_assert_eq!(back.len(), vals.len());
        // Orthonormal transform: per-plane RMSE <= step/2 (quantisation error in coefficients).
        for b in 0..n_blocks {
            for (c, &st) in steps.iter().enumerate() {
                let s = (b * 3 + c) * 64;
                let mse: f64 = (0..64).map(|i| ((back[s + i] - vals[s + i]) as f64).powi(2)).sum::<f64>() / 64.0;
                let bound = st as f64 * 0.5;
                prop_assert!(mse.sqrt() <= bound * (1.0 + 1e-3) + 1e-5, "rmse {} > {}", mse.sqrt(), bound);
            }
        }
    }
}

#[test]
fn keep_100_residual_within_quantisation_step() {
    // The issue's --keep 100 criterion on the codec side: every coefficient kept, decoded values
    // within half a step of the encoder's.
    let shape = [12usize, 8, 8];
    let bands = common::band_map_3d(&shape, &[2, 3, 3]);
    let coder = CoeffCoder::new(&shape, &bands).unwrap();
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let c: Vec<f32> = (0..20 * 768)
        .map(|_| rng.random_range(-3.0..3.0f32))
        .collect();
    let q = Quantizer::with_step(0.01);
    let qi = q.quantize_all(&c);
    let back = q.dequantize_all(&coder.decode(&coder.encode(&qi).unwrap(), 20).unwrap());
    for (a, b) in c.iter().zip(&back) {
        assert!(
            (a - b).abs() <= 0.005 * (1.0 + 1e-4) + 1e-6 * a.abs(),
            "{a} vs {b}"
        );
    }
}

#[test]
fn bits_per_nonzero_on_sparse_laplacian() {
    let shape = [36usize, 8, 8];
    let bands = common::band_map_3d(&shape, &[2, 3, 3]);
    let coder = CoeffCoder::new(&shape, &bands).unwrap();
    for &keep in &[0.02, 0.10] {
        let n_blocks = 400;
        let q = common::sparse_blocks(5, n_blocks, &bands, keep);
        let nz = q.iter().filter(|&&v| v != 0).count();
        let data = coder.encode(&q).unwrap();
        assert_eq!(coder.decode(&data, n_blocks).unwrap(), q);
        let bpc = data.len() as f64 * 8.0 / nz as f64;
        // Zero-order entropy of the same symbols (position as i.i.d. significance + value
        // magnitude/sign histogram) is an upper reference the context coder should beat.
        let n = q.len() as f64;
        let p = nz as f64 / n;
        let h_sig = -(p * p.log2() + (1.0 - p) * (1.0 - p).log2()) * n;
        let mut hist = std::collections::HashMap::new();
        for &v in q.iter().filter(|&&v| v != 0) {
            *hist.entry(v).or_insert(0usize) += 1;
        }
        let h_val: f64 = hist
            .values()
            .map(|&c| -(c as f64) * (c as f64 / nz as f64).log2())
            .sum();
        let zero_order = (h_sig + h_val) / nz as f64;
        // Band-conditional entropy (significance and value histograms per band): what an ideal
        // static per-band model would need; the adaptive coder should come close.
        let mut per_band: std::collections::HashMap<(u8, i32), usize> =
            std::collections::HashMap::new();
        let mut band_n = std::collections::HashMap::new();
        for (i, &v) in q.iter().enumerate() {
            let b = bands[i % bands.len()];
            *per_band.entry((b, v)).or_insert(0) += 1;
            *band_n.entry(b).or_insert(0usize) += 1;
        }
        let h_band: f64 = per_band
            .iter()
            .map(|(&(b, _), &c)| -(c as f64) * (c as f64 / band_n[&b] as f64).log2())
            .sum::<f64>()
            / nz as f64;
        println!(
            "keep {keep}: {nz} nonzero, {} bytes, {bpc:.2} bits/nonzero (zero-order {zero_order:.2}, band-conditional {h_band:.2})",
            data.len()
        );
        assert!(
            bpc < h_band * 1.06,
            "{bpc} vs band-conditional entropy {h_band}"
        );
        // What the block/band zero flags are worth on the same data.
        let plain = CoeffCoder::with_params(
            &shape,
            &bands,
            CoeffParams {
                zero_flags: false,
                ..Default::default()
            },
        )
        .unwrap();
        let data2 = plain.encode(&q).unwrap();
        assert_eq!(plain.decode(&data2, n_blocks).unwrap(), q);
        println!(
            "  without zero flags: {} bytes ({:.2} bits/nonzero)",
            data2.len(),
            data2.len() as f64 * 8.0 / nz as f64
        );
        assert!(bpc < zero_order, "{bpc} >= zero-order {zero_order}");
    }
}

#[test]
fn deterministic_across_thread_counts() {
    use rand::{Rng, SeedableRng};
    let run = || {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let params = ImageParams {
            wavelet: "db3".into(),
            block_shape: vec![8, 8],
            levels: vec![1, 1],
            channels: 4,
        };
        let vals: Vec<f32> = (0..50 * 4 * 64)
            .map(|_| rng.random_range(-1.0..1.0f32))
            .collect();
        let img = ImageCodec::new(&params)
            .unwrap()
            .encode(&vals, &[0.1, 0.2, 0.05, 0.3])
            .unwrap();
        let shape = [12usize, 8, 8];
        let bands = common::band_map_3d(&shape, &[2, 3, 3]);
        let q = common::sparse_blocks(8, 30, &bands, 0.02);
        let co = CoeffCoder::new(&shape, &bands).unwrap().encode(&q).unwrap();
        let (v, f) = common::grid_mesh(16);
        let me = wavetex_codec::mesh::encode_mesh(&v, &f, &Default::default())
            .unwrap()
            .bytes;
        (img, co, me)
    };
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(run);
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
        .install(run);
    assert_eq!(one, two);
}

#[test]
fn bits_per_kept_on_dwt_of_drifting_blobs() {
    let shape = [36usize, 8, 8];
    let levels = [2usize, 3, 3];
    let bands = common::band_map_3d(&shape, &levels);
    let coder = CoeffCoder::new(&shape, &bands).unwrap();
    for &keep in &[0.004, 0.02, 0.10] {
        let n_blocks = 200;
        let q = common::dwt_blocks(21, n_blocks, &shape, &levels, keep);
        let nz = q.iter().filter(|&&v| v != 0).count();
        let data = coder.encode(&q).unwrap();
        assert_eq!(coder.decode(&data, n_blocks).unwrap(), q);
        let bpc = data.len() as f64 * 8.0 / nz as f64;
        // Reference: an ideal static per-band model (band-conditional entropy of the symbols).
        let mut per_band: std::collections::HashMap<(u8, i32), usize> =
            std::collections::HashMap::new();
        let mut band_n = std::collections::HashMap::new();
        for (i, &v) in q.iter().enumerate() {
            let b = bands[i % bands.len()];
            *per_band.entry((b, v)).or_insert(0) += 1;
            *band_n.entry(b).or_insert(0usize) += 1;
        }
        let h_band: f64 = per_band
            .iter()
            .map(|(&(b, _), &c)| -(c as f64) * (c as f64 / band_n[&b] as f64).log2())
            .sum::<f64>()
            / nz as f64;
        println!("dwt blobs keep {keep}: {nz} kept, {} bytes, {bpc:.2} bits/kept (band-conditional {h_band:.2})", data.len());
        assert!(
            bpc < h_band,
            "context coder {bpc} not below the static per-band model {h_band}"
        );
        let plain = CoeffCoder::with_params(
            &shape,
            &bands,
            CoeffParams {
                zero_flags: false,
                ..Default::default()
            },
        )
        .unwrap();
        let d2 = plain.encode(&q).unwrap();
        assert_eq!(plain.decode(&d2, n_blocks).unwrap(), q);
        println!("  without zero flags: {} bytes", d2.len());
    }
}
