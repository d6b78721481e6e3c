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
