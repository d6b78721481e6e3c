use std::time::Instant;
use wavetex_wavelet::{Plan, Scratch, Wavelet};
fn t<T: wavetex_wavelet::Float>(shape: &[usize], lv: &[usize], reps: usize) {
    let w = Wavelet::from_name("db4").unwrap();
    let plan = Plan::<T>::new(&w, shape, lv).unwrap();
    let mut d: Vec<T> = (0..plan.block_len())
        .map(|i| T::from_f64(((i * 7919) % 1000) as f64 / 1000.0))
        .collect();
    let mut s = Scratch::new(&plan);
    let mut best = f64::MAX;
    for _ in 0..7 {
        let t = Instant::now();
        for _ in 0..reps {
            plan.forward(&mut d, &mut s).unwrap();
            plan.inverse(&mut d, &mut s).unwrap();
        }
        best = best.min(t.elapsed().as_secs_f64() / reps as f64);
    }
    println!("{shape:?} {lv:?} {:.1} us", best * 1e6);
}
fn main() {
    let s = [64, 64, 64];
    for lv in [
        [2, 2, 2],
        [2, 0, 0],
        [0, 2, 0],
        [0, 0, 2],
        [1, 0, 0],
        [0, 1, 0],
        [0, 0, 1],
    ] {
        t::<f64>(&s, &lv, 50);
    }
    let s = [36, 8, 8];
    for lv in [
        [2, 2, 2],
        [2, 0, 0],
        [0, 2, 0],
        [0, 0, 2],
        [1, 0, 0],
        [0, 1, 0],
        [0, 0, 1],
    ] {
        t::<f32>(&s, &lv, 5000);
    }
}
