//! Selection: exact counts, agreement with a full-sort oracle, deterministic ties, thread
//! independence.

use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use wavetex_wavelet::{
    keep_by_threshold, keep_count, select_largest, select_largest_per_block, select_largest_pooled,
    zero_all_but,
};

/// Oracle: full sort by (|v| desc, index asc), take k, sort indices.
fn oracle(v: &[f32], k: usize) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[b].abs().total_cmp(&v[a].abs()).then(a.cmp(&b)));
    let mut kept: Vec<usize> = idx[..k.min(v.len())].to_vec();
    kept.sort_unstable();
    kept
}

fn values(n: usize, seed: u64, levels: i32) -> Vec<f32> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    // Few distinct magnitudes -> many ties.
    (0..n)
        .map(|_| rng.random_range(-levels..=levels) as f32 * 0.5)
        .collect()
}

#[test]
fn keep_count_guards_float_fuzz() {
    assert_eq!(keep_count(0.02, 100), 2);
    assert_eq!(keep_count(0.07, 100), 7);
    assert_eq!(keep_count(0.1, 30), 3);
    assert_eq!(keep_count(0.021, 100), 3);
    assert_eq!(keep_count(0.5, 3), 2);
    assert_eq!(keep_count(0.0, 10), 0);
    assert_eq!(keep_count(-1.0, 10), 0);
    assert_eq!(keep_count(f64::NAN, 10), 0);
    assert_eq!(keep_count(1.0, 10), 10);
    assert_eq!(keep_count(7.0, 10), 10);
    assert_eq!(keep_count(1e-9, 10), 1);
    for n in [1usize, 7, 100, 12345] {
        for pct in 1..=100 {
            let f = pct as f64 / 100.0;
            let exact = (pct * n).div_ceil(100);
            assert_eq!(keep_count(f, n), exact, "{pct}% of {n}");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn select_matches_sort_oracle(n in 0usize..400, frac in 0.0f64..=1.0, seed in any::<u64>(), lv in 1i32..20) {
        let v = values(n, seed, lv);
        let k = keep_count(frac, n);
        let s = select_largest(&v, k);
        prop_assert_eq!(s.len(), k);
        prop_assert_eq!(&s.indices, &oracle(&v, k));
        if k > 0 {
            let min_kept = s.indices.iter().map(|&i| v[i].abs()).fold(f32::INFINITY, f32::min);
            prop_assert_eq!(s.threshold, min_kept as f64);
        }
        let mut z = v.clone();
        zero_all_but(&mut z, &s);
        for (i, (a, b)) in v.iter().zip(&z).enumerate() {
            if s.indices.binary_search(&i).is_ok() { prop_assert_eq!(a, b) } else { prop_assert_eq!(*b, 0.0) }
        }
        let t = keep_by_threshold(&v, 1.0);
        let want: Vec<usize> = (0..n).filter(|&i| v[i].abs() >= 1.0).collect();
        prop_assert_eq!(t.indices, want);
    }
}

#[test]
fn batch_selection_is_thread_independent() {
    let block = 2304;
    let v = values(block * 50, 3, 40);
    let k = keep_count(0.05, block);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            (
                select_largest_per_block(&v, block, k),
                select_largest_pooled(&v, k * 50),
            )
        })
    };
    let (a1, p1) = run(1);
    let (a4, p4) = run(4);
    assert_eq!(a1, a4);
    assert_eq!(p1, p4);
    assert_eq!(p1.len(), k * 50);
    assert_eq!(p1.indices, oracle(&v, k * 50));
    assert_eq!(a1.len(), 50);
    for (b, s) in a1.iter().enumerate() {
        assert_eq!(s.len(), k);
        assert_eq!(s.indices, oracle(&v[b * block..(b + 1) * block], k));
    }
    assert!(select_largest_per_block(&v, 0, 3).is_empty());
}

/// Inputs of at least `RADIX_SELECT_MIN_LEN` values take the radix select: the same selection
/// and threshold as the sort oracle, with many ties, with distinct values, with infinities and
/// NaNs (a NaN magnitude ranks above every number), for `f32` and `f64`.
#[test]
fn the_radix_select_of_large_inputs_matches_the_oracle() {
    use wavetex_wavelet::select::RADIX_SELECT_MIN_LEN;
    let n = RADIX_SELECT_MIN_LEN * 3 + 17;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let tied = values(n, 5, 30);
    let distinct: Vec<f32> = (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect();
    let mut special = distinct.clone();
    for (i, x) in [
        f32::NAN,
        -f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        0.0,
        -0.0,
    ]
    .into_iter()
    .enumerate()
    {
        special[i * 1000 + 3] = x;
    }
    for (name, v) in [
        ("tied", &tied),
        ("distinct", &distinct),
        ("special", &special),
    ] {
        for k in [1, 2, 7, n / 100, n / 3, n - 1, n] {
            let s = select_largest(v, k);
            assert_eq!(s.indices, oracle(v, k), "{name}, k = {k}");
            let want = s
                .indices
                .iter()
                .map(|&i| v[i].abs())
                .min_by(|a, b| a.total_cmp(b))
                .expect("k > 0");
            assert_eq!(
                s.threshold.to_bits(),
                f64::from(want).to_bits(),
                "{name}, k = {k}"
            );
            // The f64 path gives the same positions.
            let v64: Vec<f64> = v.iter().map(|&x| f64::from(x)).collect();
            assert_eq!(
                select_largest(&v64, k).indices,
                s.indices,
                "{name} as f64, k = {k}"
            );
        }
    }
}
