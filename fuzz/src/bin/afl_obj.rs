//! AFL++ target: the OBJ reader (`wavetex_fuzz::mesh`).
fn main() {
    afl::fuzz_nohook!(|data: &[u8]| {
        let _ = wavetex_fuzz::mesh(data, "obj");
    });
}
