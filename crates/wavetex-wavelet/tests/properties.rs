//! Property tests: perfect reconstruction, Parseval, fast path == reference path.

use proptest::prelude::*;
use wavetex_wavelet::{
    select_largest, wavedecn, waverecn, zero_all_but, Levels, Mode, Plan, Scratch, Wavelet,
};

const MODES: [Mode; 4] = [
    Mode::Periodization,
    Mode::Symmetric,
    Mode::Periodic,
    Mode::Zero,
];

fn all_wavelets() -> Vec<Wavelet> {
    Wavelet::names()
        .map(|n| Wavelet::from_name(n).unwrap())
        .collect()
}

fn orthogonal_wavelets() -> Vec<Wavelet> {
    all_wavelets()
        .into_iter()
        .filter(|w| w.is_orthogonal())
        .collect()
}

/// 1e-12 (relative to the data scale), widened only by the filter bank's own tabulated PR defect.
fn pr_tol(w: &Wavelet, levels: usize, scale: f64) -> f64 {
    (1e-12 + 4.0 * levels.max(1) as f64 * w.pr_defect()) * scale.max(1.0)
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn data_for(len: usize, seed: u64) -> Vec<f64> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..len).map(|_| rng.random_range(-4.0..4.0)).collect()
}

/// Shape (1..=3 axes) with per-axis levels such that every length is divisible by 2^level.
fn dyadic_case() -> impl Strategy<Value = (Vec<usize>, Vec<usize>)> {
    prop::collection::vec((1usize..=5, 0usize..=3), 1..=3).prop_map(|v| {
        let shape = v.iter().map(|&(m, l)| m << l).collect();
        let levels = v.iter().map(|&(_, l)| l).collect();
        (shape, levels)
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn general_perfect_reconstruction(
        shape in prop::collection::vec(1usize..=13, 1..=3),
        lv in prop::collection::vec(0usize..=3, 3),
        wi in any::<prop::sample::Index>(),
        mi in 0usize..4,
        seed in any::<u64>(),
    ) {
        let ws = all_wavelets();
        let w = ws[wi.index(ws.len())];
        let mode = MODES[mi];
        let levels: Vec<usize> = lv[..shape.len()].to_vec();
        let n: usize = shape.iter().product();
        let x = data_for(n, seed);
        let c = wavedecn(&x, &shape, &w, mode, Levels::PerAxis(levels.clone()), None).unwrap();
        let y = waverecn(&c).unwrap();
        prop_assert_eq!(&y.shape, &shape);
        let total: usize = levels.iter().sum();
        let err = max_abs_diff(&x, &y.data);
        prop_assert!(err <= pr_tol(&w, total, 4.0), "{} {:?} err {}", w.name(), mode, err);
    }

    #[test]
    fn fast_path_f64_reconstruction_parseval_and_reference(
        (shape, levels) in dyadic_case(),
        wi in any::<prop::sample::Index>(),
        seed in any::<u64>(),
    ) {
        let ws = all_wavelets();
        let w = ws[wi.index(ws.len())];
        let n: usize = shape.iter().product();
        let x = data_for(n, seed);
        let plan = Plan::<f64>::new(&w, &shape, &levels).unwrap();
        let mut s = Scratch::new(&plan);
        let mut c = x.clone();
        plan.forward(&mut c, &mut s).unwrap();
        let total: usize = levels.iter().sum();

        check_against_reference(&x, &c, &shape, &levels, &w, &plan)?;

        if w.is_orthogonal() {
            let ex: f64 = x.iter().map(|v| v * v).sum();
            let ec: f64 = c.iter().map(|v| v * v).sum();
            let tol = 1e-12 + 4.0 * total.max(1) as f64 * w.pr_defect();
            prop_assert!((ex - ec).abs() <= tol * ex, "{} Parseval {} vs {}", w.name(), ex, ec);
        }
        let mut y = c.clone();
        plan.inverse(&mut y, &mut s).unwrap();
        let err = max_abs_diff(&x, &y);
        prop_assert!(err <= pr_tol(&w, total, 4.0), "{} err {}", w.name(), err);
    }

    #[test]
    fn fast_path_f32_reconstruction(
        (shape, levels) in dyadic_case(),
        wi in any::<prop::sample::Index>(),
        seed in any::<u64>(),
    ) {
        let ws = all_wavelets();
        let w = ws[wi.index(ws.len())];
        let n: usize = shape.iter().product();
        let x: Vec<f32> = data_for(n, seed).iter().map(|&v| v as f32).collect();
        let plan = Plan::<f32>::new(&w, &shape, &levels).unwrap();
        let mut s = Scratch::new(&plan);
        let mut y = x.clone();
        plan.forward(&mut y, &mut s).unwrap();
        plan.inverse(&mut y, &mut s).unwrap();
        let total = levels.iter().sum::<usize>().max(1) as f32;
        for (a, b) in x.iter().zip(&y) {
            // f32 rounding: a few ulps of the data scale per pass.
            prop_assert!((a - b).abs() <= 4.0 * 1e-6 * total * 4.0 + 1e-6 * a.abs());
        }
    }

    /// Orthogonal + periodization: the error of keeping the k largest coefficients is exactly the
    /// energy of the dropped ones, and no other k-subset (here: a shifted window) does better.
    #[test]
    fn largest_coefficients_minimise_l2_error(
        (shape, levels) in dyadic_case(),
        wi in any::<prop::sample::Index>(),
        frac in 0.05f64..0.9,
        seed in any::<u64>(),
    ) {
        let ws = orthogonal_wavelets();
        let w = ws[wi.index(ws.len())];
        let n: usize = shape.iter().product();
        let x = data_for(n, seed);
        let plan = Plan::<f64>::new(&w, &shape, &levels).unwrap();
        let mut s = Scratch::new(&plan);
        let mut c = x.clone();
        plan.forward(&mut c, &mut s).unwrap();
        let k = wavetex_wavelet::keep_count(frac, n);
        let sel = select_largest(&c, k);
        let dropped: f64 = (0..n).filter(|i| sel.indices.binary_search(i).is_err()).map(|i| c[i] * c[i]).sum();
        let mut kept = c.clone();
        zero_all_but(&mut kept, &sel);
        plan.inverse(&mut kept, &mut s).unwrap();
        let err: f64 = x.iter().zip(&kept).map(|(a, b)| (a - b).powi(2)).sum();
        let ex: f64 = x.iter().map(|v| v * v).sum();
        let total = levels.iter().sum::<usize>().max(1) as f64;
        let tol = (1e-12 + 4.0 * total * w.pr_defect()) * ex;
        prop_assert!((err - dropped).abs() <= tol, "err {} dropped {}", err, dropped);
        // Any other k-subset drops at least as much energy.
        let other: Vec<usize> = (0..k).map(|i| (i + n / 2) % n).collect();
        let other_dropped: f64 = (0..n).filter(|i| !other.contains(i)).map(|i| c[i] * c[i]).sum();
        prop_assert!(dropped <= other_dropped + 1e-12 * ex);
    }
}

/// A band's box (`[start, end)` per axis), its reference values and its expected band id.
type Region<'a> = (Vec<(usize, usize)>, &'a [f64], usize);

/// The fast path's Mallat layout holds exactly the reference `wavedecn` bands, and
/// `band_map` labels each with the documented id.
fn check_against_reference(
    x: &[f64],
    c: &[f64],
    shape: &[usize],
    levels: &[usize],
    w: &Wavelet,
    plan: &Plan<f64>,
) -> Result<(), TestCaseError> {
    // Same numbers as the reference path, at the documented Mallat positions and band ids.
    let r = wavedecn(
        x,
        shape,
        w,
        Mode::Periodization,
        Levels::PerAxis(levels.to_vec()),
        None,
    )
    .unwrap();
    let map = plan.band_map().unwrap();
    let max_l = levels.iter().copied().max().unwrap_or(0);
    let mut strides = vec![1usize; shape.len()];
    for d in (0..shape.len().saturating_sub(1)).rev() {
        strides[d] = strides[d + 1] * shape[d + 1];
    }
    let mut id = 1usize;
    let mut regions: Vec<Region> = Vec::new();
    regions.push((
        shape
            .iter()
            .zip(levels)
            .map(|(&nn, &l)| (0, nn >> l))
            .collect(),
        &r.approx.data,
        0,
    ));
    for (li, lev) in r.details.iter().enumerate() {
        let l = max_l - li;
        for (key, arr) in &lev.bands {
            let mut reg = Vec::new();
            for d in 0..shape.len() {
                let nn = shape[d];
                match lev.axes.iter().position(|&a| a == d) {
                    Some(p) if key.as_bytes()[p] == b'd' => reg.push((nn >> l, nn >> (l - 1))),
                    Some(_) => reg.push((0, nn >> l)),
                    None => reg.push((0, nn >> levels[d])),
                }
            }
            regions.push((reg, &arr.data, id));
            id += 1;
        }
    }
    prop_assert_eq!(id, plan.band_count());
    for (reg, vals, bid) in regions {
        let mut k = 0;
        let mut idx: Vec<usize> = reg.iter().map(|r| r.0).collect();
        loop {
            let off: usize = idx.iter().zip(&strides).map(|(i, s)| i * s).sum();
            prop_assert!((c[off] - vals[k]).abs() <= 1e-12 * 8.0, "value mismatch");
            prop_assert_eq!(map[off] as usize, bid);
            k += 1;
            let mut d = shape.len();
            loop {
                if d == 0 {
                    break;
                }
                d -= 1;
                idx[d] += 1;
                if idx[d] < reg[d].1 {
                    break;
                }
                idx[d] = reg[d].0;
                if d == 0 {
                    d = usize::MAX;
                    break;
                }
            }
            if d == usize::MAX || reg.iter().any(|r| r.0 >= r.1) {
                break;
            }
        }
        prop_assert_eq!(k, vals.len());
    }

    Ok(())
}

#[test]
fn fast_path_matches_reference_on_larger_blocks() {
    // Long contiguous runs (in-place "direct" kernels) and transposed tiles, several wavelets.
    for (name, shape, levels) in [
        ("db4", vec![32usize, 8, 64], vec![2usize, 2, 2]),
        ("sym5", vec![64, 64, 16], vec![2, 3, 1]),
        ("bior4.4", vec![48, 64], vec![3, 2]),
        ("db1", vec![256, 40], vec![4, 3]),
    ] {
        let w = Wavelet::from_name(name).unwrap();
        let n: usize = shape.iter().product();
        let x = data_for(n, 11);
        let plan = Plan::<f64>::new(&w, &shape, &levels).unwrap();
        let mut s = Scratch::new(&plan);
        let mut c = x.clone();
        plan.forward(&mut c, &mut s).unwrap();
        check_against_reference(&x, &c, &shape, &levels, &w, &plan).unwrap();
        plan.inverse(&mut c, &mut s).unwrap();
        let total: usize = levels.iter().sum();
        assert!(
            max_abs_diff(&x, &c) <= pr_tol(&w, total, 4.0),
            "{name} {shape:?}"
        );
    }
}

#[test]
fn batch_equals_per_block_and_is_thread_independent() {
    let w = Wavelet::from_name("db4").unwrap();
    let shape = [36, 8, 8];
    let plan = Plan::<f32>::new(&w, &shape, &[2, 2, 2]).unwrap();
    let blocks = 37;
    let x: Vec<f32> = data_for(blocks * plan.block_len(), 7)
        .iter()
        .map(|&v| v as f32)
        .collect();
    let mut per_block = x.clone();
    let mut s = Scratch::new(&plan);
    for b in per_block.chunks_exact_mut(plan.block_len()) {
        plan.forward(b, &mut s).unwrap();
    }
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut y = x.clone();
        pool.install(|| plan.forward_batch(&mut y)).unwrap();
        y
    };
    let one = run(1);
    let three = run(3);
    assert_eq!(
        one.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        per_block.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    assert_eq!(
        one.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        three.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    let mut back = three.clone();
    plan.inverse_batch(&mut back).unwrap();
    for (a, b) in x.iter().zip(&back) {
        assert!((a - b).abs() <= 1e-5 * (1.0 + a.abs()));
    }
    assert!(plan
        .forward_batch(&mut vec![0.0f32; plan.block_len() + 1])
        .is_err());
}

#[test]
fn plan_rejects_bad_levels_and_lengths() {
    let w = Wavelet::from_name("db2").unwrap();
    let e = Plan::<f64>::new(&w, &[12, 8], &[3, 1]).unwrap_err();
    assert!(matches!(
        e,
        wavetex_wavelet::WaveletError::NotDivisible {
            axis: 0,
            len: 12,
            levels: 3,
            max: 2
        }
    ));
    assert!(Plan::<f64>::new(&w, &[12, 8], &[1]).is_err());
    assert!(Plan::<f64>::new(&w, &[usize::MAX, 4], &[0, 1]).is_err());
    let p = Plan::<f64>::new(&w, &[12, 8], &[2, 0]).unwrap();
    assert!(p.forward(&mut [0.0; 95], &mut Scratch::new(&p)).is_err());
    assert_eq!(p.band_count(), 3);
    assert_eq!(wavetex_wavelet::max_dyadic_levels(12), 2);
    assert_eq!(wavetex_wavelet::max_levels(64, 8), 3);
    assert_eq!(wavetex_wavelet::max_levels(5, 8), 0);
}
