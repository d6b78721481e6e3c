//! A CLI without surprises (issue #14, item 5): `synth` into a non-empty folder refuses unless
//! `--force`, which leaves nothing of the old capture; `capture check` names its two texel
//! counts and the model's one is what `build` and `inspect` say; a capture.json works where a
//! folder does (`eval` finds the folder's heldout.json); `--quiet` prints nothing.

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
        "wavetex {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn text(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn synth_refuses_a_non_empty_folder_and_force_replaces_it() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cap = dir.path().join("cap");
    ok(&["synth", s(&cap), "--views", "6", "--size", "32", "--quiet"]);
    let views_before = std::fs::read_dir(cap.join("unfiltered")).unwrap().count();
    assert_eq!(views_before, 6);
    // A stray file and a second synth with fewer views.
    std::fs::write(cap.join("notes.txt"), b"mine").unwrap();
    let out = wavetex(&["synth", s(&cap), "--views", "4", "--size", "32"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("exists and is not empty") && err.contains("--force"),
        "{err}"
    );
    assert!(cap.join("notes.txt").is_file(), "refusal removed a file");
    let out = ok(&["synth", s(&cap), "--views", "4", "--size", "32", "--force"]);
    assert!(text(&out).contains("capture.json"));
    assert!(!cap.join("notes.txt").exists(), "--force left an old file");
    assert_eq!(
        std::fs::read_dir(cap.join("unfiltered")).unwrap().count(),
        4
    );
    // Nothing temporary left beside it; the new capture reads.
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n != "cap")
        .collect();
    assert!(left.is_empty(), "{left:?}");
    ok(&["capture", "check", s(&cap)]);
    // --force does not remove a folder that is no capture.
    let other = dir.path().join("other");
    std::fs::create_dir(&other).unwrap();
    std::fs::write(other.join("keep.txt"), b"x").unwrap();
    let out = wavetex(&[
        "synth",
        s(&other),
        "--force",
        "--views",
        "4",
        "--size",
        "32",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("holds no capture.json"));
    assert!(other.join("keep.txt").is_file());
    // An empty folder is fine without --force.
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let out = ok(&[
        "synth",
        s(&empty),
        "--views",
        "4",
        "--size",
        "32",
        "--quiet",
    ]);
    assert!(out.stdout.is_empty() && out.stderr.is_empty());
}

/// The number after `label` on a line of `text`.
fn count_after(text: &str, label: &str) -> usize {
    text.lines()
        .find_map(|l| l.trim().strip_prefix(label))
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.trim_end_matches(':').parse().ok())
        .unwrap_or_else(|| panic!("no {label:?} in\n{text}"))
}

#[test]
fn texel_counts_are_named_and_agree() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cap = dir.path().join("cap");
    ok(&["synth", s(&cap), "--views", "8", "--size", "48", "--quiet"]);
    let check = text(&ok(&["capture", "check", s(&cap.join("capture.json"))]));
    let model_texels = count_after(&check, "texels (model)");
    let _capture_texels = count_after(&check, "texels (capture mesh)");
    let json: serde_json::Value =
        serde_json::from_slice(&ok(&["capture", "check", s(&cap), "--json"]).stdout).unwrap();
    assert_eq!(json["model_texels"].as_u64(), Some(model_texels as u64));
    let model = dir.path().join("m.wtex");
    let build = text(&ok(&[
        "build",
        s(&cap.join("capture.json")),
        "-o",
        s(&model),
    ]));
    assert_eq!(count_after(&build, "texels"), model_texels, "{build}");
    let inspect: serde_json::Value =
        serde_json::from_slice(&ok(&["inspect", s(&model), "--json"]).stdout).unwrap();
    assert_eq!(
        inspect["meta"]["texels"].as_u64(),
        Some(model_texels as u64)
    );
    let fit = text(&ok(&[
        "fit",
        s(&cap),
        "--dump",
        s(&dir.path().join("maps")),
    ]));
    assert!(fit.contains(&model_texels.to_string()), "{fit}");
    // --quiet: nothing at all on success.
    let q = ok(&[
        "fit",
        s(&cap),
        "--dump",
        s(&dir.path().join("maps2")),
        "--quiet",
    ]);
    assert!(q.stdout.is_empty() && q.stderr.is_empty());
    assert!(dir.path().join("maps2").join("summary.json").is_file());
}

#[test]
fn shared_spot_12_small_counts_agree() {
    let cap = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/fixtures/spot-12-small"
    ));
    if !cap.join("capture.json").is_file() {
        eprintln!("skipping: ../shared/fixtures/spot-12-small not found");
        return;
    }
    let check = text(&ok(&["capture", "check", s(cap)]));
    let model_texels = count_after(&check, "texels (model)");
    let dir = tempfile::tempdir().expect("tempdir");
    let model = dir.path().join("m.wtex");
    let build = text(&ok(&["build", s(cap), "-o", s(&model)]));
    assert_eq!(
        count_after(&build, "texels"),
        model_texels,
        "{check}\n{build}"
    );
    eprintln!(
        "spot-12-small: capture mesh {} texels, model {model_texels}",
        count_after(&check, "texels (capture mesh)")
    );
}

/// `synth --second-coat` makes an object of two specular materials, and `build` says so: the
/// summary names the glossy coat's material and the first coat's (the default
/// `--specular-map materials`); `texel-ks` and
/// `texel` build other files; a malformed coat is refused naming the option's form.
#[test]
fn a_two_coat_object_builds_with_two_materials_and_the_specular_map_options() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cap = dir.path().join("cap");
    ok(&[
        "synth",
        s(&cap),
        "--views",
        "36",
        "--size",
        "128",
        "--second-coat",
        "0.3,0.06",
        "--quiet",
    ]);
    let mut files = Vec::new();
    for map in ["materials", "texel-ks", "texel"] {
        let out = dir.path().join(format!("{map}.wtex"));
        let o = ok(&["build", s(&cap), "-o", s(&out), "--specular-map", map]);
        let t = text(&o);
        let line = t.lines().find(|l| l.contains("specular:"));
        match map {
            "texel" => assert!(line.is_none(), "{t}"),
            _ => {
                let line = line.unwrap_or_else(|| panic!("no specular line:\n{t}"));
                // The glossy coat (sigma 0.06) and the first one (sigma 0.12 to 0.2 with
                // height, which may take more than one material).
                let sigmas: Vec<f64> = line
                    .split("sigma ")
                    .skip(1)
                    .filter_map(|x| x.split_whitespace().next()?.parse().ok())
                    .collect();
                assert!(sigmas.len() >= 2, "{line}");
                assert!(sigmas.iter().any(|&x| (0.05..0.07).contains(&x)), "{line}");
                assert!(sigmas.iter().any(|&x| (0.12..0.2).contains(&x)), "{line}");
                assert_eq!(map == "texel-ks", line.contains("own K_s"), "{line}");
            }
        }
        files.push(std::fs::read(&out).expect("model"));
    }
    assert_ne!(files[0], files[1]);
    assert_ne!(files[0], files[2]);
    for bad in ["0.3", "0.3,0", "-1,0.1", "x,0.1"] {
        let arg = format!("--second-coat={bad}");
        let o = wavetex(&["synth", s(&dir.path().join("bad")), &arg]);
        assert!(!o.status.success(), "--second-coat {bad} accepted");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("--second-coat") && err.contains("KS"), "{err}");
    }
}
