//! `wavetex inspect --max-memory`: a model whose header asks for more than the budget is refused
//! with an error naming the section and the limit, and exits non-zero; the default budget reads
//! it.

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_wavetex");

fn wavetex(args: &[&str]) -> std::process::Output {
    Command::new(BIN).args(args).output().expect("run wavetex")
}

#[test]
fn inspect_refuses_a_model_above_max_memory() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cap = dir.path().join("cap");
    let model = dir.path().join("m.wtex");
    let (cap_s, model_s) = (cap.to_str().unwrap(), model.to_str().unwrap());
    for args in [
        &["synth", cap_s, "--views", "4", "--size", "24"][..],
        &["build", cap_s, "-o", model_s, "--quiet"][..],
    ] {
        let out = wavetex(args);
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let ok = wavetex(&["inspect", model_s]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let ok = wavetex(&["inspect", model_s, "--max-memory", "256M"]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );

    let out = wavetex(&["inspect", model_s, "--max-memory", "1M"]);
    assert!(!out.status.success(), "decoded within 1 MiB");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("META section"), "{err}");
    assert!(err.contains("memory limit of 1,048,576 bytes"), "{err}");
    assert!(err.contains("--max-memory"), "{err}");

    let out = wavetex(&["inspect", model_s, "--max-memory", "lots"]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--max-memory"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn build_within_a_small_memory_budget_writes_the_same_file() {
    // `build --memory`: images over a quarter of the budget are decoded where used, said on
    // standard error; the file is the one the default budget writes. A bad size is refused.
    let dir = tempfile::tempdir().expect("tempdir");
    let cap = dir.path().join("cap");
    let (a, b) = (dir.path().join("a.wtex"), dir.path().join("b.wtex"));
    let (cap_s, a_s, b_s) = (
        cap.to_str().unwrap(),
        a.to_str().unwrap(),
        b.to_str().unwrap(),
    );
    let synth = wavetex(&["synth", cap_s, "--views", "4", "--size", "24"]);
    assert!(
        synth.status.success(),
        "{}",
        String::from_utf8_lossy(&synth.stderr)
    );
    let held = wavetex(&["build", cap_s, "-o", a_s]);
    assert!(
        held.status.success(),
        "{}",
        String::from_utf8_lossy(&held.stderr)
    );
    assert!(!String::from_utf8_lossy(&held.stderr).contains("decoded where used"));
    let small = wavetex(&["build", cap_s, "-o", b_s, "--memory", "4K"]);
    let err = String::from_utf8_lossy(&small.stderr);
    assert!(small.status.success(), "{err}");
    assert!(err.contains("decoded where used"), "{err}");
    let (x, y) = (std::fs::read(&a).expect("a"), std::fs::read(&b).expect("b"));
    assert!(x.len() > 100);
    assert!(x == y, "files differ ({} vs {} bytes)", x.len(), y.len());
    let bad = wavetex(&["build", cap_s, "-o", b_s, "--memory", "lots"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--memory"));
}
