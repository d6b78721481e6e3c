//! Reference tests against `../shared/reference/wavelets/*.json` (skipped when absent).

use serde_json::Value;
use wavetex_wavelet::{dwt, idwt, wavedecn, waverecn, Levels, Mode, Plan, Scratch, Wavelet};

fn load(name: &str) -> Option<Value> {
    let dir = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/reference/wavelets"
    );
    let path = format!("{dir}/{name}");
    match std::fs::read_to_string(&path) {
        Ok(s) => Some(serde_json::from_str(&s).expect("reference JSON parses")),
        Err(_) => {
            eprintln!("skipping: ../shared not found ({path})");
            None
        }
    }
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn rmse(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "length mismatch");
    if a.is_empty() {
        return 0.0;
    }
    (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
}

#[test]
fn filters_match_pywt_tables() {
    let Some(j) = load("pywt_filters.json") else {
        return;
    };
    let filters = j["filters"].as_object().expect("filters object");
    assert!(filters.len() >= 100);
    for (name, f) in filters {
        let w = Wavelet::from_name(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(w.name(), name);
        assert_eq!(
            w.is_orthogonal(),
            f["orthogonal"].as_bool().expect("bool"),
            "{name}"
        );
        for (key, got) in [
            ("dec_lo", w.dec_lo()),
            ("dec_hi", w.dec_hi()),
            ("rec_lo", w.rec_lo()),
            ("rec_hi", w.rec_hi()),
        ] {
            let want = floats(&f[key]);
            assert_eq!(got.len(), want.len(), "{name} {key}");
            assert_eq!(w.filter_len(), want.len());
            for (g, e) in got.iter().zip(&want) {
                assert!((g - e).abs() <= 1e-12, "{name} {key}: {g} vs {e}");
            }
        }
    }
    // The families the issue names.
    for n in 1..=38 {
        assert_eq!(
            Wavelet::from_name(&format!("db{n}")).unwrap().filter_len(),
            2 * n
        );
    }
    for n in 2..=20 {
        assert!(Wavelet::from_name(&format!("sym{n}")).is_ok());
    }
    for n in 1..=17 {
        assert!(Wavelet::from_name(&format!("coif{n}")).is_ok());
    }
    assert!(Wavelet::from_name("haar").is_ok());
    assert!(!Wavelet::from_name("bior4.4").unwrap().is_orthogonal());
    assert!(Wavelet::from_name("db39").is_err());
}

#[test]
fn matlab_dwt_cases() {
    let Some(j) = load("matlab_dwt.json") else {
        return;
    };
    let cases = j["cases"].as_array().expect("cases");
    assert!(cases.len() > 800);
    let (mut worst_pywt, mut worst_matlab) = (0.0f64, 0.0f64);
    for c in cases {
        let name = c["wavelet"].as_str().unwrap();
        let mode = Mode::from_name(c["mode"].as_str().unwrap()).unwrap();
        let w = Wavelet::from_name(name).unwrap();
        let x = floats(&c["data"]);
        let (ca, cd) = dwt(&x, &w, mode);
        let ctx = format!("{name} {:?} n={}", mode, x.len());
        let p = rmse(&ca, &floats(&c["pywt_filters"]["approx"]))
            .max(rmse(&cd, &floats(&c["pywt_filters"]["detail"])));
        let m = rmse(&ca, &floats(&c["matlab_filters"]["approx"]))
            .max(rmse(&cd, &floats(&c["matlab_filters"]["detail"])));
        assert!(p <= 1e-10, "{ctx}: RMSE vs pywt filters {p}");
        assert!(m <= 5e-5, "{ctx}: RMSE vs MATLAB filters {m}");
        worst_pywt = worst_pywt.max(p);
        worst_matlab = worst_matlab.max(m);
        // And the inverse gives the input back.
        // Tolerance: 1e-12, widened only by the tabulated filters' own PR defect.
        let y = idwt(&ca, &cd, &w, mode, x.len()).unwrap();
        let scale = x.iter().fold(1.0f64, |a, v| a.max(v.abs()));
        let tol = (1e-12 + 4.0 * w.pr_defect()) * scale;
        assert!(
            rmse(&x, &y) <= tol,
            "{ctx}: reconstruction {} > {tol}",
            rmse(&x, &y)
        );
    }
    eprintln!("matlab_dwt: {} cases, worst RMSE vs pywt filters {worst_pywt:e}, vs MATLAB filters {worst_matlab:e}", cases.len());
}

#[test]
fn pywt_wavedecn_cases() {
    let Some(j) = load("pywt_wavedecn.json") else {
        return;
    };
    let cases = j["cases"].as_array().expect("cases");
    assert!(!cases.is_empty());
    let mut checked_fast = 0;
    for c in cases {
        let name = c["wavelet"].as_str().unwrap();
        let mode = Mode::from_name(c["mode"].as_str().unwrap()).unwrap();
        let w = Wavelet::from_name(name).unwrap();
        let level = c["level"].as_u64().unwrap() as usize;
        let shape: Vec<usize> = c["shape"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap() as usize)
            .collect();
        let data = floats(&c["data"]);
        let ctx = format!("{name} {mode:?} level {level} shape {shape:?}");
        let co = wavedecn(&data, &shape, &w, mode, Levels::Uniform(level), None).unwrap();
        let shape_of = |v: &Value| -> Vec<usize> {
            v["shape"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_u64().unwrap() as usize)
                .collect()
        };
        assert_eq!(co.approx.shape, shape_of(&c["approx"]), "{ctx}");
        let e = rmse(&co.approx.data, &floats(&c["approx"]["values"]));
        assert!(e <= 1e-10, "{ctx}: approx RMSE {e}");
        let details = c["details"].as_array().unwrap();
        assert_eq!(details.len(), co.details.len(), "{ctx}");
        for (lev, want) in co.details.iter().zip(details) {
            let want = want.as_object().unwrap();
            assert_eq!(lev.bands.len(), want.len(), "{ctx}");
            for (key, arr) in &lev.bands {
                let w = &want[key];
                assert_eq!(arr.shape, shape_of(w), "{ctx} {key}");
                let e = rmse(&arr.data, &floats(&w["values"]));
                assert!(e <= 1e-10, "{ctx} {key}: RMSE {e}");
            }
        }
        let back = waverecn(&co).unwrap();
        assert_eq!(back.shape, shape);
        assert!(rmse(&back.data, &data) <= 1e-12, "{ctx}: waverecn");

        // The in-place fast path gives the same numbers, in Mallat layout.
        let levels = vec![level; shape.len()];
        if mode == Mode::Periodization {
            if let Ok(plan) = Plan::<f64>::new(&w, &shape, &levels) {
                let mut buf = data.clone();
                let mut s = Scratch::new(&plan);
                plan.forward(&mut buf, &mut s).unwrap();
                // Approximation block sits at the origin.
                let ash = &co.approx.shape;
                let mut k = 0;
                for (i, v) in buf.iter().enumerate() {
                    let idx = unravel(i, &shape);
                    if idx.iter().zip(ash).all(|(a, b)| a < b) {
                        let e = (v - co.approx.data[k]).abs();
                        assert!(e <= 1e-10, "{ctx}: fast approx");
                        k += 1;
                    }
                }
                assert_eq!(k, co.approx.data.len());
                plan.inverse(&mut buf, &mut s).unwrap();
                assert!(rmse(&buf, &data) <= 1e-12, "{ctx}: fast inverse");
                checked_fast += 1;
            }
        }
    }
    assert!(checked_fast >= 2);
}

fn unravel(mut i: usize, shape: &[usize]) -> Vec<usize> {
    let mut idx = vec![0; shape.len()];
    for d in (0..shape.len()).rev() {
        idx[d] = i % shape[d];
        i /= shape[d];
    }
    idx
}
