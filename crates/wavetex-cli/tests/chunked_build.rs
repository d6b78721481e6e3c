//! `wavetex build --work DIR`: the build's stages run as separate processes (as a job array
//! would run them, two chunks at once) write the same file as a one-shot build; a build that
//! lost some of its work files resumes from the others to the same file; a stage run out of
//! order, a work file of another build and a damaged one are errors naming the file and field.

use std::path::Path;
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_wavetex");

fn wavetex(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("run wavetex")
}

fn ok(args: &[&str]) -> Output {
    let out = wavetex(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn err(args: &[&str]) -> String {
    let out = wavetex(args);
    assert!(!out.status.success(), "{args:?} succeeded");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// Runs every stage of a chunked build as its own process, `n` chunks, the chunks of each
/// chunked stage two at a time (concurrently).
fn run_stages(cap: &str, out: &str, work: &str, n: usize, extra: &[&str]) {
    let base = |stage: &str| -> Vec<String> {
        let mut v: Vec<String> = [
            "build", cap, "-o", out, "--quiet", "--work", work, "--stage",
        ]
        .iter()
        .map(|x| x.to_string())
        .collect();
        v.push(stage.into());
        v.extend(extra.iter().map(|x| x.to_string()));
        v
    };
    for stage in ["unwrap", "fit", "residual", "encode"] {
        if stage == "fit" || stage == "encode" {
            let a = base(stage);
            ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
            continue;
        }
        for pair in (0..n).collect::<Vec<_>>().chunks(2) {
            let children: Vec<_> = pair
                .iter()
                .map(|i| {
                    let mut a = base(stage);
                    a.push("--chunk".into());
                    a.push(format!("{i}/{n}"));
                    Command::new(BIN).args(&a).output_async()
                })
                .collect();
            for (i, c) in pair.iter().zip(children) {
                let out = c.wait_with_output().expect("wait");
                assert!(
                    out.status.success(),
                    "{stage} {i}/{n}: {}",
                    String::from_utf8_lossy(&out.stderr)
                );
            }
        }
    }
}

trait Spawn {
    fn output_async(&mut self) -> std::process::Child;
}

impl Spawn for Command {
    fn output_async(&mut self) -> std::process::Child {
        self.stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("spawn wavetex")
    }
}

#[test]
fn stages_as_separate_processes_write_the_one_shot_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cap = dir.path().join("cap");
    ok(&["synth", s(&cap), "--views", "10", "--size", "40"]);
    for (name, extra) in [
        ("default", &[][..]),
        (
            "separate, photometric normals",
            &["--residual", "separate", "--normals", "photometric"][..],
        ),
    ] {
        let one = dir.path().join(format!("one-{}.wtex", extra.len()));
        let mut a = vec!["build", s(&cap), "-o", s(&one), "--quiet"];
        a.extend(extra);
        ok(&a);
        let work = dir.path().join(format!("work-{}", extra.len()));
        let staged = dir.path().join(format!("staged-{}.wtex", extra.len()));
        run_stages(s(&cap), s(&staged), s(&work), 4, extra);
        let (x, y) = (
            std::fs::read(&one).expect("one-shot"),
            std::fs::read(&staged).expect("staged"),
        );
        assert!(
            x == y,
            "{name}: the staged build differs from the one-shot build"
        );
    }
}

#[test]
fn an_interrupted_build_resumes_from_its_finished_chunks() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cap = dir.path().join("cap");
    ok(&["synth", s(&cap), "--views", "9", "--size", "40"]);
    let one = dir.path().join("one.wtex");
    ok(&["build", s(&cap), "-o", s(&one), "--quiet"]);
    let work = dir.path().join("work");
    let out = dir.path().join("chunked.wtex");
    let all = [
        "build",
        s(&cap),
        "-o",
        s(&out),
        "--work",
        s(&work),
        "--chunks",
        "3",
    ];
    ok(&all);
    let expected = std::fs::read(&one).expect("one-shot");
    assert!(std::fs::read(&out).expect("chunked") == expected);
    // As if killed during the residual stage: one residual chunk and the model are missing.
    std::fs::remove_file(work.join("residual-1-of-3.bin")).expect("remove");
    std::fs::remove_file(&out).expect("remove");
    let again = ok(&all);
    let log = String::from_utf8_lossy(&again.stderr);
    for done in [
        "unwrap-0-of-3.bin",
        "unwrap-2-of-3.bin",
        "fit.bin",
        "residual-2-of-3.bin",
    ] {
        assert!(
            log.contains(&format!("done earlier: {}", s(&work.join(done)))),
            "{log}"
        );
    }
    let redone = format!("done earlier: {}", s(&work.join("residual-1-of-3.bin")));
    assert!(!log.contains(&redone), "{log}");
    assert!(std::fs::read(&out).expect("resumed") == expected);
}

#[test]
fn stages_out_of_order_other_builds_and_damaged_files_are_errors_naming_them() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cap = dir.path().join("cap");
    ok(&["synth", s(&cap), "--views", "6", "--size", "32"]);
    let work = dir.path().join("work");
    let out = dir.path().join("m.wtex");
    let stage = |st: &str, extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = [
            "build",
            s(&cap),
            "-o",
            s(&out),
            "--quiet",
            "--work",
            s(&work),
        ]
        .iter()
        .map(|x| x.to_string())
        .collect();
        v.push("--stage".into());
        v.push(st.into());
        v.extend(extra.iter().map(|x| x.to_string()));
        v
    };
    let run_err = |v: Vec<String>| err(&v.iter().map(String::as_str).collect::<Vec<_>>());
    let run_ok = |v: Vec<String>| {
        ok(&v.iter().map(String::as_str).collect::<Vec<_>>());
    };
    // A chunked stage needs its chunk; a merge stage takes none; a chunk index must fit.
    assert!(run_err(stage("unwrap", &[])).contains("--chunk"));
    assert!(run_err(stage("fit", &["--chunk", "0/2"])).contains("chunk"));
    let e = run_err(stage("unwrap", &["--chunk", "2/2"]));
    assert!(
        e.contains("--chunk") && e.contains("below the count"),
        "{e}"
    );
    let e = run_err(stage("unwrap", &["--chunk", "0/7"]));
    assert!(e.contains("7 chunks") && e.contains("6 views"), "{e}");
    // The fit before every unwrap chunk: the missing views are named.
    run_ok(stage("unwrap", &["--chunk", "0/2"]));
    let e = run_err(stage("fit", &[]));
    assert!(
        e.contains("views 3..6") && e.contains("--stage unwrap"),
        "{e}"
    );
    // The residual before the fit.
    let e = run_err(stage("residual", &["--chunk", "0/2"]));
    assert!(e.contains("fit.bin") && e.contains("--stage fit"), "{e}");
    // A job of another build (other options) in this folder is refused: the folder's atlas is
    // this build's.
    let mut other = stage("unwrap", &["--chunk", "1/2"]);
    other.extend(["--keep".to_string(), "5".to_string()]);
    let e = run_err(other.clone());
    assert!(e.contains("atlas.bin") && e.contains("key"), "{e}");
    // A chunk of another build copied in is refused by name.
    let work2 = dir.path().join("work2");
    let other: Vec<String> = other
        .into_iter()
        .map(|a| {
            if a == s(&work) {
                s(&work2).to_string()
            } else {
                a
            }
        })
        .collect();
    run_ok(other);
    std::fs::copy(
        work2.join("unwrap-1-of-2.bin"),
        work.join("unwrap-1-of-2.bin"),
    )
    .expect("copy");
    let e = run_err(stage("fit", &[]));
    assert!(
        e.contains("unwrap-1-of-2.bin") && e.contains("key") && e.contains("other options"),
        "{e}"
    );
    // Chunks of two different counts overlap.
    run_ok(stage("unwrap", &["--chunk", "1/2"]));
    run_ok(stage("unwrap", &["--chunk", "2/3"]));
    let e = run_err(stage("fit", &[]));
    assert!(e.contains("overlap") && e.contains("stale"), "{e}");
    std::fs::remove_file(work.join("unwrap-2-of-3.bin")).expect("remove");
    // A truncated chunk: an error naming the file and the field where the data ran out.
    let f = work.join("unwrap-1-of-2.bin");
    let bytes = std::fs::read(&f).expect("read");
    std::fs::write(&f, &bytes[..bytes.len() - 100]).expect("truncate");
    let e = run_err(stage("fit", &[]));
    assert!(
        e.contains("unwrap-1-of-2.bin") && e.contains("truncated"),
        "{e}"
    );
    // Not a work file at all.
    std::fs::write(&f, b"hello").expect("write");
    let e = run_err(stage("fit", &[]));
    assert!(
        e.contains("unwrap-1-of-2.bin") && e.contains("header"),
        "{e}"
    );
    // Repaired, the build goes on, and nothing was written to the model path before the end.
    assert!(!out.exists());
    std::fs::remove_file(&f).expect("remove");
    run_ok(stage("unwrap", &["--chunk", "1/2"]));
    run_ok(stage("fit", &[]));
    run_ok(stage("residual", &["--chunk", "0/2"]));
    let e = run_err(stage("encode", &[]));
    assert!(
        e.contains("views 3..6") && e.contains("--stage residual"),
        "{e}"
    );
    assert!(!out.exists());
    run_ok(stage("residual", &["--chunk", "1/2"]));
    run_ok(stage("encode", &[]));
    assert!(out.exists());
}

#[test]
fn a_chunked_build_refuses_the_options_it_cannot_split() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cap = dir.path().join("cap");
    ok(&["synth", s(&cap), "--views", "4", "--size", "24"]);
    let out = dir.path().join("m.wtex");
    let work = dir.path().join("work");
    let e = err(&[
        "build",
        s(&cap),
        "-o",
        s(&out),
        "--work",
        s(&work),
        "--plain-residual",
    ]);
    assert!(
        e.contains("plain_residual") && e.contains("one process"),
        "{e}"
    );
    let e = err(&[
        "build",
        s(&cap),
        "-o",
        s(&out),
        "--work",
        s(&work),
        "--target-bytes",
        "9000",
    ]);
    assert!(e.contains("--target-bytes") || e.contains("--work"), "{e}");
    assert!(!out.exists());
}
