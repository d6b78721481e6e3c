use wavetex_wavelet::{Plan, Scratch, Wavelet};
fn main() {
    let w = Wavelet::from_name("db4").unwrap();
    let plan = Plan::<f64>::new(&w, &[64, 64, 64], &[2, 2, 2]).unwrap();
    let mut d: Vec<f64> = (0..plan.block_len())
        .map(|i| ((i * 7919) % 1000) as f64 / 1000.0)
        .collect();
    let mut s = Scratch::new(&plan);
    for _ in 0..1500 {
        plan.forward(&mut d, &mut s).unwrap();
        plan.inverse(&mut d, &mut s).unwrap();
    }
}
