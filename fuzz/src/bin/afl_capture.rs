//! AFL++ target: `capture.json` reading (`wavetex_fuzz::capture`).
fn main() {
    afl::fuzz_nohook!(|data: &[u8]| {
        let _ = wavetex_fuzz::capture(data);
    });
}
