//! CPU-time measurement of the benchmark shapes (for an oversubscribed machine, where wall
//! time is unreliable): prints per-iteration wall time and the main thread's CPU time.
//! `cargo run --release -p wavetex-wavelet --example bench_cpu -- [iters]`, with
//! RAYON_NUM_THREADS=1 for the single-thread figure.
use std::time::Instant;
use wavetex_wavelet::{Plan, Scratch, Wavelet};

fn thread_cpu_ns() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| {
            s.split_whitespace()
                .next()
                .and_then(|v| v.parse::<f64>().ok())
        })
        .unwrap_or(f64::NAN)
}

fn main() {
    let iters: usize = std::env::args()
        .nth(1)
        .and_then(|v| v.parse().ok())
        .unwrap_or(5);
    let w = Wavelet::from_name("db4").unwrap();
    let only_block = std::env::args().nth(2).as_deref() == Some("block");
    let plan = Plan::<f32>::new(&w, &[36, 8, 8], &[2, 2, 2]).unwrap();
    let mut batch: Vec<f32> = (0..5856 * plan.block_len())
        .map(|i| ((i * 7919) % 1000) as f32 * 1e-3)
        .collect();
    let mut s = Scratch::new(&plan);
    // Single-thread, no rayon: sequential loop over blocks.
    let (t0, c0) = (Instant::now(), thread_cpu_ns());
    let iters_b = if only_block { 0 } else { iters };
    for _ in 0..iters_b {
        for b in batch.chunks_exact_mut(plan.block_len()) {
            plan.forward(b, &mut s).unwrap();
        }
        for b in batch.chunks_exact_mut(plan.block_len()) {
            plan.inverse(b, &mut s).unwrap();
        }
    }
    let (wall, cpu) = (t0.elapsed().as_secs_f64(), (thread_cpu_ns() - c0) * 1e-9);
    println!(
        "batch_5856x36x8x8_f32_fwd_inv sequential: wall {:.4} s/iter, cpu {:.4} s/iter",
        wall / iters_b.max(1) as f64,
        cpu / iters_b.max(1) as f64
    );
    let t0 = Instant::now();
    for _ in 0..iters_b {
        plan.forward_batch(&mut batch).unwrap();
        plan.inverse_batch(&mut batch).unwrap();
    }
    println!(
        "batch forward_batch+inverse_batch, {} threads: wall {:.4} s/iter",
        rayon::current_num_threads(),
        t0.elapsed().as_secs_f64() / iters_b.max(1) as f64
    );

    let plan = Plan::<f64>::new(&w, &[64, 64, 64], &[2, 2, 2]).unwrap();
    let mut block: Vec<f64> = (0..plan.block_len())
        .map(|i| ((i * 7919) % 1000) as f64 * 1e-3)
        .collect();
    let mut s = Scratch::new(&plan);
    let n = iters * 20;
    let (t0, c0) = (Instant::now(), thread_cpu_ns());
    for _ in 0..n {
        plan.forward(&mut block, &mut s).unwrap();
        plan.inverse(&mut block, &mut s).unwrap();
    }
    let (wall, cpu) = (t0.elapsed().as_secs_f64(), (thread_cpu_ns() - c0) * 1e-9);
    println!(
        "block_64x64x64_f64_fwd_inv: wall {:.5} s/iter, cpu {:.5} s/iter",
        wall / n as f64,
        cpu / n as f64
    );
}
