//! `deploy/slurm.sh` against a stand-in `sbatch` that runs each submission at once (the tasks of
//! an array in turn, `SLURM_ARRAY_TASK_ID` set, as Slurm sets it): the submissions come in the
//! order of the stages, each depending on the one before, the arrays span the chunks, and the
//! model is the one-shot build's, byte for byte. What it cannot show: Slurm's own scheduling.

use std::path::Path;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_wavetex");

const FAKE_SBATCH: &str = r#"#!/usr/bin/env bash
set -euo pipefail
array="" dep="" wrap=""
while (($#)); do
  case $1 in
    --parsable) shift ;;
    --array) array=$2; shift 2 ;;
    --dependency) dep=$2; shift 2 ;;
    --wrap) wrap=$2; shift 2 ;;
    *) shift 2 ;;
  esac
done
echo "$array|$dep|$wrap" >> "$FAKE_SBATCH_LOG"
id=$((1000 + $(wc -l < "$FAKE_SBATCH_LOG")))
if [[ -n $array ]]; then
  for ((i = ${array%-*}; i <= ${array#*-}; i++)); do
    SLURM_ARRAY_TASK_ID=$i bash -c "$wrap" > /dev/null
  done
else
  bash -c "$wrap" > /dev/null
fi
echo "$id"
"#;

#[test]
fn the_slurm_script_submits_the_stages_in_order_and_builds_the_one_shot_file() {
    if Command::new("bash").arg("--version").output().is_err() {
        eprintln!("skipped: no bash on this machine");
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let s = |p: &Path| p.to_str().expect("utf-8").to_string();
    let cap = d.join("cap");
    let run = |args: &[&str]| {
        let out = Command::new(BIN).args(args).output().expect("run wavetex");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    run(&["synth", &s(&cap), "--views", "7", "--size", "32", "--quiet"]);
    let one = d.join("one.wtex");
    run(&["build", &s(&cap), "-o", &s(&one), "--quiet", "--keep", "3"]);
    let bin_dir = d.join("bin");
    std::fs::create_dir(&bin_dir).expect("mkdir");
    let sbatch = bin_dir.join("sbatch");
    std::fs::write(&sbatch, FAKE_SBATCH).expect("write sbatch");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&sbatch, std::fs::Permissions::from_mode(0o755)).expect("chmod");
    }
    let log = d.join("sbatch.log");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/slurm.sh");
    let out_model = d.join("slurm.wtex");
    let work = d.join("work");
    let path = format!(
        "{}:{}",
        s(&bin_dir),
        std::env::var("PATH").unwrap_or_default()
    );
    let out = Command::new("bash")
        .arg(&script)
        .args([
            &s(&cap),
            &s(&out_model),
            &s(&work),
            "3",
            "--",
            "--keep",
            "3",
        ])
        .env("PATH", path)
        .env("FAKE_SBATCH_LOG", &log)
        .env("WAVETEX_BIN", BIN)
        .env("WAVETEX_MEM", "1G")
        .output()
        .expect("run deploy/slurm.sh");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let submissions = std::fs::read_to_string(&log).expect("sbatch log");
    let rows: Vec<Vec<&str>> = submissions
        .lines()
        .map(|l| l.splitn(3, '|').collect())
        .collect();
    assert_eq!(rows.len(), 5, "{submissions}");
    let stages = ["capture check", "unwrap", "fit", "residual", "encode"];
    for (i, (row, stage)) in rows.iter().zip(stages).enumerate() {
        assert!(row[2].contains(stage), "submission {i}: {row:?}");
        let array = if stage == "unwrap" || stage == "residual" {
            "0-2"
        } else {
            ""
        };
        assert_eq!(row[0], array, "submission {i}: {row:?}");
        let dep = if i == 0 {
            String::new()
        } else {
            format!("afterok:{}", 1000 + i)
        };
        assert_eq!(row[1], dep, "submission {i}: {row:?}");
    }
    assert!(
        std::fs::read(&out_model).expect("the model") == std::fs::read(&one).expect("one-shot"),
        "the Slurm build differs from the one-shot build"
    );
}
