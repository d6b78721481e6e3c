//! Hostile inputs through the binary: view names that would write outside `render -o`, files
//! outside the capture folder, what `capture check` must refuse as `build` would, warnings in
//! text and `--json`, the render manifest and the cleaning of leftover temporary files.
//! Every capture is synthesized here (`wavetex synth`, fixed seed), no network.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::{json, Value};

const BIN: &str = env!("CARGO_BIN_EXE_wavetex");

fn wavetex(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("run wavetex")
}

fn ok(args: &[&str]) -> Output {
    let out = wavetex(args);
    assert!(
        out.status.success(),
        "wavetex {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs a command that must fail; returns its stderr.
fn fails(args: &[&str]) -> String {
    let out = wavetex(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "wavetex {args:?} succeeded:\n{err}");
    err
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// A small synthetic capture `tmp/cap` (6 views of 32 x 32).
fn synth(tmp: &Path) -> PathBuf {
    let cap = tmp.join("cap");
    ok(&["synth", s(&cap), "--views", "6", "--size", "32"]);
    cap
}

fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn write_json(p: &Path, v: &Value) {
    std::fs::write(p, serde_json::to_string_pretty(v).unwrap()).unwrap();
}

/// Sets the modification time of `p` ten minutes back.
fn age(p: &Path) {
    std::fs::File::options()
        .write(true)
        .open(p)
        .unwrap()
        .set_modified(std::time::SystemTime::now() - std::time::Duration::from_secs(600))
        .unwrap();
}

#[test]
fn render_never_writes_outside_its_output_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let cap = synth(tmp.path());
    let model = tmp.path().join("m.wtex");
    ok(&["build", s(&cap), "-o", s(&model), "--quiet"]);
    let deep = tmp.path().join("a/b");
    std::fs::create_dir_all(&deep).unwrap();
    let abs = tmp.path().join("abs-target");
    let doc = read_json(&cap.join("capture.json"));
    for bad in ["../../x", s(&abs), "a/b", "nul\u{0}byte", ".."] {
        let mut v = json!({"views": [doc["views"][0].clone(), doc["views"][1].clone()]});
        v["views"][1]["name"] = json!(bad);
        let views = deep.join("views.json");
        write_json(&views, &v);
        let out = deep.join("renders");
        let err = fails(&["render", s(&model), "--views", s(&views), "-o", s(&out)]);
        assert!(err.contains("views[1].name"), "{bad:?}: {err}");
        assert!(!out.exists(), "{bad:?}: render created {}", out.display());
    }
    // A view too large to rasterize is refused before anything is allocated, with the limit.
    let mut v = json!({"views": [doc["views"][0].clone()]});
    v["views"][0]["camera"]["width"] = json!(32768);
    v["views"][0]["camera"]["height"] = json!(32768);
    let views = deep.join("huge.json");
    write_json(&views, &v);
    let out = deep.join("renders");
    let err = fails(&["render", s(&model), "--views", s(&views), "-o", s(&out)]);
    assert!(
        err.contains("views[0].camera") && err.contains("8388608"),
        "{err}"
    );
    assert!(!out.exists());
    // Nothing landed where the names pointed.
    assert!(!tmp.path().join("x.png").exists());
    assert!(!deep.join("x.png").exists() && !tmp.path().join("a/x.png").exists());
    assert!(!tmp.path().join("abs-target.png").exists());
}

#[test]
fn capture_check_and_build_refuse_names_that_are_not_file_names() {
    let tmp = tempfile::tempdir().unwrap();
    let cap = synth(tmp.path());
    let file = cap.join("capture.json");
    let mut v = read_json(&file);
    v["views"][2]["name"] = json!("../../x");
    write_json(&file, &v);
    let err = fails(&["capture", "check", s(&cap)]);
    assert!(
        err.contains("views[2].name") && err.contains("capture.json"),
        "{err}"
    );
    let model = tmp.path().join("m.wtex");
    let err = fails(&["build", s(&cap), "-o", s(&model), "--quiet"]);
    assert!(err.contains("views[2].name"), "{err}");
    assert!(!model.exists());
}

#[test]
fn files_outside_the_capture_need_allow_outside_paths() {
    let tmp = tempfile::tempdir().unwrap();
    let cap = synth(tmp.path());
    let file = cap.join("capture.json");
    let mut v = read_json(&file);
    let elsewhere = tmp.path().join("elsewhere");
    std::fs::create_dir(&elsewhere).unwrap();
    let name = v["views"][3]["filtered"].as_str().unwrap().to_string();
    std::fs::copy(cap.join(&name), elsewhere.join("f.png")).unwrap();
    v["views"][3]["filtered"] = json!("../elsewhere/f.png");
    write_json(&file, &v);
    let err = fails(&["capture", "check", s(&cap)]);
    assert!(
        err.contains("views[3].filtered") && err.contains("outside the capture folder"),
        "{err}"
    );
    let model = tmp.path().join("m.wtex");
    let err = fails(&["build", s(&cap), "-o", s(&model), "--quiet"]);
    assert!(err.contains("views[3].filtered"), "{err}");
    ok(&["capture", "check", s(&cap), "--allow-outside-paths"]);
    ok(&[
        "build",
        s(&cap),
        "-o",
        s(&model),
        "--quiet",
        "--allow-outside-paths",
    ]);
    assert!(model.is_file());
    // A mesh that is a symlink to a device is refused at once, allowed or not.
    let mut v = read_json(&file);
    v["mesh"] = json!("zero.obj");
    write_json(&file, &v);
    std::os::unix::fs::symlink("/dev/zero", cap.join("zero.obj")).unwrap();
    let err = fails(&["capture", "check", s(&cap)]);
    assert!(err.contains("mesh") && err.contains("outside"), "{err}");
    let err = fails(&["capture", "check", s(&cap), "--allow-outside-paths"]);
    assert!(err.contains("not a regular file"), "{err}");
}

#[test]
fn capture_check_refuses_what_build_would_and_names_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    let cap = synth(tmp.path());
    let file = cap.join("capture.json");
    let good = read_json(&file);
    let mut v = good.clone();
    v["views"][1]["camera"]["world_to_camera"][0][3] = json!(1e300);
    write_json(&file, &v);
    let err = fails(&["capture", "check", s(&cap)]);
    assert!(err.contains("views[1].camera.world_to_camera"), "{err}");
    let mut v = good.clone();
    v["views"][0]["camera"]["width"] = json!(32768);
    v["views"][0]["camera"]["height"] = json!(32768);
    write_json(&file, &v);
    let err = fails(&["capture", "check", s(&cap)]);
    assert!(
        err.contains("views[0].camera") && err.contains("268435456"),
        "{err}"
    );
    // A vertex at 1e30 collapses the quantized mesh.
    write_json(&file, &good);
    let mesh = cap.join(good["mesh"].as_str().unwrap());
    let mut obj = std::fs::read_to_string(&mesh).unwrap();
    let n = obj.lines().filter(|l| l.starts_with("v ")).count();
    obj.push_str(&format!("v 1e30 1e30 1e30\nf 1 2 {}\n", n + 1));
    std::fs::write(&mesh, obj).unwrap();
    let err = fails(&["capture", "check", s(&cap)]);
    assert!(
        err.contains("mesh") && err.contains("quantisation"),
        "{err}"
    );
}

#[test]
fn warnings_are_printed_and_in_the_json() {
    let tmp = tempfile::tempdir().unwrap();
    let cap = synth(tmp.path());
    let file = cap.join("capture.json");
    let mut v = read_json(&file);
    v["views"][4]["light"]["intensity"] = json!(0.0);
    write_json(&file, &v);
    let out = ok(&["capture", "check", s(&cap), "--json"]);
    let j: Value = serde_json::from_slice(&out.stdout).unwrap();
    let warnings = j["warnings"].as_array().expect("warnings array");
    assert!(
        warnings
            .iter()
            .any(|w| w["field"] == "views[4].light.intensity"),
        "{warnings:?}"
    );
    let out = ok(&["capture", "check", s(&cap)]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("warning:") && err.contains("views[4].light.intensity"),
        "{err}"
    );
    // Without the oddity: no warning.
    let mut v = read_json(&file);
    v["views"][4]["light"]["intensity"] = json!(1.0);
    write_json(&file, &v);
    let out = ok(&["capture", "check", s(&cap), "--json"]);
    let j: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["warnings"], json!([]));
}

#[test]
fn eval_prints_the_capture_warnings_and_keeps_them_in_the_report() {
    let tmp = tempfile::tempdir().unwrap();
    let cap = synth(tmp.path());
    let file = cap.join("capture.json");
    let mut v = read_json(&file);
    v["views"][4]["light"]["intensity"] = json!(0.0);
    write_json(&file, &v);
    let out_dir = tmp.path().join("report");
    let out = ok(&["eval", s(&cap), "--keep", "2", "-o", s(&out_dir)]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("warning:") && err.contains("views[4].light.intensity"),
        "{err}"
    );
    let report = read_json(&out_dir.join("report.json"));
    let warnings = report["warnings"]
        .as_array()
        .expect("warnings in report.json");
    assert!(
        warnings.iter().any(|w| w
            .as_str()
            .is_some_and(|w| w.contains("capture.json: views[4].light.intensity"))),
        "{warnings:?}"
    );
    // --quiet prints only errors.
    let out = ok(&["eval", s(&cap), "--keep", "2", "-o", s(&out_dir), "--quiet"]);
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn render_writes_a_manifest_last_and_runs_clean_stale_temporaries() {
    let tmp = tempfile::tempdir().unwrap();
    let cap = synth(tmp.path());
    let work = tmp.path().join("work");
    std::fs::create_dir(&work).unwrap();
    let stale_build = work.join(".wavetex-tmpKILLED");
    std::fs::write(&stale_build, b"half a model").unwrap();
    age(&stale_build);
    let model = work.join("m.wtex");
    ok(&["build", s(&cap), "-o", s(&model), "--quiet"]);
    assert!(!stale_build.exists(), "build left the stale temporary");
    let out = tmp.path().join("renders");
    ok(&[
        "render",
        s(&model),
        "--views",
        s(&cap.join("capture.json")),
        "-o",
        s(&out),
    ]);
    let m = read_json(&out.join("manifest.json"));
    let files: Vec<&str> = m["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap())
        .collect();
    assert_eq!(
        files,
        ["000.png", "001.png", "002.png", "003.png", "004.png", "005.png"]
    );
    assert_eq!(m["options"]["format"], "png8");
    for f in &files {
        assert!(out.join(f).is_file());
    }
    // A second run with two views into the same folder: its manifest lists only its files,
    // a stale temporary is gone, a fresh one (a run still writing) is kept.
    let stale = out.join(".wavetex-tmpOLD");
    let fresh = out.join(".wavetex-tmpNEW");
    std::fs::write(&stale, b"x").unwrap();
    std::fs::write(&fresh, b"x").unwrap();
    age(&stale);
    let doc = read_json(&cap.join("capture.json"));
    let two = tmp.path().join("two.json");
    write_json(
        &two,
        &json!({"views": [doc["views"][0].clone(), doc["views"][5].clone()]}),
    );
    ok(&[
        "render",
        s(&model),
        "--views",
        s(&two),
        "-o",
        s(&out),
        "--format",
        "exr",
    ]);
    let m = read_json(&out.join("manifest.json"));
    assert_eq!(m["files"], json!(["000.exr", "005.exr"]));
    assert!(!stale.exists() && fresh.exists());
}
