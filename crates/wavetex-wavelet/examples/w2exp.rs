use std::time::Instant;
use wavetex_wavelet::{Plan, Wavelet};
fn main() {
    let w = Wavelet::from_name("db4").unwrap();
    let plan = Plan::<f32>::new(&w, &[36, 8, 8], &[2, 2, 2]).unwrap();
    let nb: usize = std::env::var("NB")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5856);
    let reps = 5856 / nb;
    let mut batch: Vec<f32> = (0..nb * plan.block_len())
        .map(|i| ((i * 7919) % 1000) as f32 / 1000.0)
        .collect();
    let mut best = f64::MAX;
    for _ in 0..8 {
        let t = Instant::now();
        for _ in 0..reps {
            plan.forward_batch(&mut batch).unwrap();
            plan.inverse_batch(&mut batch).unwrap();
        }
        best = best.min(t.elapsed().as_secs_f64());
    }
    println!(
        "nb {nb} reps {reps} threads {} best {:.2} ms",
        rayon::current_num_threads(),
        best * 1e3
    );
}
