//! AFL++ target: the model decoder (`wavetex_fuzz::model`).
fn main() {
    let limits = wavetex_fuzz::limits();
    afl::fuzz_nohook!(|data: &[u8]| {
        let _ = wavetex_fuzz::model(data, &limits);
    });
}
