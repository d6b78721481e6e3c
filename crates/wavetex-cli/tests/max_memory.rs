//! `wavetex inspect --max-memory`: a model whose header asks for more than the budget is refused
//! with an error naming the section and the limit, and exits non-zero; the default budget reads
//! it.

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_wavetex");

fn wavetex(args: &[&str]) -> std::process::Output {
    Command::new(BIN).args(args).output().expect("run wavetex")
}

/// A 4-view 64 x 64 synthetic capture in `dir/cap`: 426 KB of decoded images, 4,444 texels at
/// the default atlas density.
fn capture_64(dir: &std::path::Path) -> std::path::PathBuf {
    let cap = dir.join("cap");
    let cap_s = cap.to_str().expect("utf-8 path");
    let synth = wavetex(&["synth", cap_s, "--views", "4", "--size", "64"]);
    assert!(
        synth.status.success(),
        "{}",
        String::from_utf8_lossy(&synth.stderr)
    );
    cap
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
    // (A coarse atlas, so that its texel-view arrays fit the small budget: 4 views of 64 x 64
    // take 426 KB of decoded images, 2,537 texels x 4 views x 80 bytes 812 KB.)
    let dir = tempfile::tempdir().expect("tempdir");
    let cap = capture_64(dir.path());
    let (a, b) = (dir.path().join("a.wtex"), dir.path().join("b.wtex"));
    let (cap_s, a_s, b_s) = (
        cap.to_str().unwrap(),
        a.to_str().unwrap(),
        b.to_str().unwrap(),
    );
    let coarse = ["--texels-per-pixel", "0.5"];
    let held = wavetex(&[&["build", cap_s, "-o", a_s][..], &coarse].concat());
    assert!(
        held.status.success(),
        "{}",
        String::from_utf8_lossy(&held.stderr)
    );
    assert!(!String::from_utf8_lossy(&held.stderr).contains("decoded where used"));
    let small = wavetex(
        &[
            &["build", cap_s, "-o", b_s, "--memory", "1500K"][..],
            &coarse,
        ]
        .concat(),
    );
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

#[test]
fn build_refuses_texel_view_arrays_over_the_budget_before_unwrapping() {
    // The same capture at the default atlas density (4,444 texels x 4 views x 80 bytes, 1.36 MiB)
    // within 1500K (1.10 MiB for those arrays) and --no-spill: refused once the atlas is laid
    // out, with the counts, the estimate and what to change; no model is written, one-shot or
    // chunked. A budget that holds them builds; a density out of range is refused.
    let dir = tempfile::tempdir().expect("tempdir");
    let cap = capture_64(dir.path());
    let out = dir.path().join("m.wtex");
    let work = dir.path().join("work");
    let (cap_s, out_s, work_s) = (
        cap.to_str().unwrap(),
        out.to_str().unwrap(),
        work.to_str().unwrap(),
    );
    for extra in [&[][..], &["--work", work_s][..]] {
        let r = wavetex(
            &[
                &[
                    "build",
                    cap_s,
                    "-o",
                    out_s,
                    "--memory",
                    "1500K",
                    "--no-spill",
                ][..],
                extra,
            ]
            .concat(),
        );
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success(), "{extra:?}: built within 1500K");
        for want in [
            "the atlas has 4444 texels for 4 views",
            "would take about 1.36 MiB",
            "over the 1.10 MiB",
            "--memory",
            "--texels-per-pixel, now 1",
        ] {
            assert!(err.contains(want), "{extra:?}: {want:?} not in {err}");
        }
        assert!(!out.exists(), "{extra:?}: a model was written");
    }
    // A chunk of the unwrapping holds its rows only: not refused. The fit stage merges them.
    let base = [
        "build",
        cap_s,
        "-o",
        out_s,
        "--memory",
        "1500K",
        "--no-spill",
        "--work",
        work_s,
    ];
    let unwrap = wavetex(&[&base[..], &["--stage", "unwrap", "--chunk", "1/2"]].concat());
    assert!(
        unwrap.status.success(),
        "{}",
        String::from_utf8_lossy(&unwrap.stderr)
    );
    let fit = wavetex(&[&base[..], &["--stage", "fit"]].concat());
    assert!(!fit.status.success());
    assert!(String::from_utf8_lossy(&fit.stderr).contains("would take about 1.36 MiB"));
    let ok = wavetex(&["build", cap_s, "-o", out_s, "--memory", "2M", "--quiet"]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(out.exists());
    for bad in ["0", "-1", "NaN", "100"] {
        let arg = format!("--texels-per-pixel={bad}");
        let r = wavetex(&["build", cap_s, "-o", out_s, &arg]);
        assert!(!r.status.success(), "--texels-per-pixel {bad} accepted");
        assert!(String::from_utf8_lossy(&r.stderr).contains("--texels-per-pixel"));
    }
}

#[test]
fn build_over_the_budget_spills_to_scratch_files_and_writes_the_same_model() {
    // The capture above within 1500K, spilling allowed: the arrays go to unnamed files in
    // --scratch (blocks of 64 KiB and more here, `WAVETEX_SPILL_MIN_BYTES`; 1 MiB by default)
    // and the model is the one a build in memory writes, byte for byte, one-shot and chunked.
    // Nothing is left in the scratch folder. With a scratch folder that does not exist the
    // memory bound applies (refused as with --no-spill), and the refusal says why.
    let dir = tempfile::tempdir().expect("tempdir");
    let cap = capture_64(dir.path());
    let scratch = dir.path().join("scratch");
    std::fs::create_dir(&scratch).expect("scratch");
    let (a, b, c) = (
        dir.path().join("a.wtex"),
        dir.path().join("b.wtex"),
        dir.path().join("c.wtex"),
    );
    let work = dir.path().join("work");
    let s = |p: &std::path::Path| p.to_str().unwrap().to_string();
    let (cap_s, scratch_s, work_s) = (s(&cap), s(&scratch), s(&work));
    let mem = wavetex(&["build", &cap_s, "-o", &s(&a), "--quiet"]);
    assert!(
        mem.status.success(),
        "{}",
        String::from_utf8_lossy(&mem.stderr)
    );
    let spill = |out: &std::path::Path, extra: &[&str]| {
        Command::new(BIN)
            .args([
                "build",
                &cap_s,
                "-o",
                &s(out),
                "--memory",
                "1500K",
                "--scratch",
                &scratch_s,
            ])
            .args(extra)
            .env("WAVETEX_SPILL_MIN_BYTES", "65536")
            .output()
            .expect("run wavetex")
    };
    for (out, extra) in [(&b, &[][..]), (&c, &["--work", work_s.as_str()][..])] {
        let r = spill(out, extra);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(r.status.success(), "{extra:?}: {err}");
        assert!(err.contains("blocks spilled to files"), "{extra:?}: {err}");
        assert!(
            std::fs::read(&a).expect("a") == std::fs::read(out).expect("spilled"),
            "{extra:?}: the spilled build wrote another model"
        );
        assert_eq!(std::fs::read_dir(&scratch).expect("scratch").count(), 0);
    }
    let missing = dir.path().join("no-such-folder");
    let r = Command::new(BIN)
        .args([
            "build",
            &cap_s,
            "-o",
            &s(&b),
            "--memory",
            "1500K",
            "--scratch",
        ])
        .arg(&missing)
        .output()
        .expect("run wavetex");
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success(), "{err}");
    assert!(err.contains("no scratch files in"), "{err}");
    assert!(err.contains("would take about 1.36 MiB"), "{err}");
}

/// `report.json` of an eval without its timings (`seconds` of every point).
fn report_without_timings(out: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(out.join("report.json")).expect("report.json");
    let mut v: serde_json::Value = serde_json::from_str(&text).expect("report JSON");
    for p in v["points"].as_array_mut().expect("points") {
        p.as_object_mut().expect("point").remove("seconds");
    }
    v
}

#[test]
fn eval_fit_and_separation_report_over_the_budget_spill_and_give_the_same_figures() {
    // `eval`, `fit` and `separation-report` take the build's --memory, --scratch and
    // --no-spill: within 1500K their
    // large arrays (here blocks of 64 KiB and more) go to unnamed files in --scratch, and the
    // figures are those of a run in memory; nothing is left in the scratch folder.
    let dir = tempfile::tempdir().expect("tempdir");
    let cap = capture_64(dir.path());
    let scratch = dir.path().join("scratch");
    std::fs::create_dir(&scratch).expect("scratch");
    let s = |p: &std::path::Path| p.to_str().unwrap().to_string();
    let (cap_s, scratch_s) = (s(&cap), s(&scratch));
    let run = |args: &[&str], spill: bool| {
        let mut c = Command::new(BIN);
        c.args(args);
        if spill {
            c.args(["--memory", "1500K", "--scratch", &scratch_s])
                .env("WAVETEX_SPILL_MIN_BYTES", "65536");
        }
        let r = c.output().expect("run wavetex");
        assert!(
            r.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&r.stderr)
        );
        r
    };
    let (ea, eb) = (dir.path().join("eval-a"), dir.path().join("eval-b"));
    run(
        &["eval", &cap_s, "--keep", "1", "-o", &s(&ea), "--quiet"],
        false,
    );
    let r = run(&["eval", &cap_s, "--keep", "1", "-o", &s(&eb)], true);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("blocks spilled to files"), "{err}");
    assert_eq!(report_without_timings(&ea), report_without_timings(&eb));
    assert_eq!(std::fs::read_dir(&scratch).expect("scratch").count(), 0);

    let (fa, fb) = (dir.path().join("fit-a"), dir.path().join("fit-b"));
    let a = run(&["fit", &cap_s, "--dump", &s(&fa), "--json"], false);
    let b = run(&["fit", &cap_s, "--dump", &s(&fb), "--json"], true);
    let err = String::from_utf8_lossy(&b.stderr);
    assert!(err.contains("blocks spilled to files"), "{err}");
    let json = |o: &std::process::Output, dump: &std::path::Path| {
        let text = String::from_utf8_lossy(&o.stdout).replace(&s(dump), "DUMP");
        let mut v: serde_json::Value = serde_json::from_str(&text).expect("fit JSON");
        if let Some(m) = v.as_object_mut() {
            m.remove("seconds");
        }
        v
    };
    assert_eq!(json(&a, &fa), json(&b, &fb));
    for f in ["kd.png", "status.png"] {
        assert_eq!(
            std::fs::read(fa.join(f)).ok(),
            std::fs::read(fb.join(f)).ok(),
            "{f}"
        );
    }
    assert_eq!(std::fs::read_dir(&scratch).expect("scratch").count(), 0);

    // `separation-report` too (one method): the same text and JSON.
    let (ja, jb) = (dir.path().join("sep-a.json"), dir.path().join("sep-b.json"));
    let sep = |j: &std::path::Path, spill: bool| {
        let j = s(j);
        run(
            &[
                "separation-report",
                &cap_s,
                "--methods",
                "circular",
                "--json",
                &j,
            ],
            spill,
        )
    };
    let (a, b) = (sep(&ja, false), sep(&jb, true));
    let err = String::from_utf8_lossy(&b.stderr);
    assert!(err.contains("blocks spilled to files"), "{err}");
    assert_eq!(a.stdout, b.stdout);
    assert_eq!(
        std::fs::read(&ja).expect("json a"),
        std::fs::read(&jb).expect("json b")
    );
    assert_eq!(std::fs::read_dir(&scratch).expect("scratch").count(), 0);
}
