#!/usr/bin/env bash
# A chunked wavetex build on a Slurm cluster: four dependent submissions, two of them job arrays.
#
#   deploy/slurm.sh CAPTURE OUT.wtex WORK [CHUNKS] [-- BUILD OPTIONS...]
#
# CAPTURE, OUT.wtex's folder and WORK must be on storage every node sees (the work folder holds
# the stages' results: about 28 bytes per texel-view, 0.3 GB for 72 views of 2048²). CHUNKS
# (default 8, at most one per view) chunks of the views per array. BUILD OPTIONS are those of
# `wavetex build` (--keep, --layout, ...); every job gets the same, so they agree on the build.
#
#   1. check            wavetex capture check: every image decoded once, warnings in its log
#   2. unwrap  [array]  --stage unwrap --chunk $SLURM_ARRAY_TASK_ID/CHUNKS
#   3. fit              --stage fit        (merges the unwrapped chunks)
#   4. residual [array] --stage residual --chunk $SLURM_ARRAY_TASK_ID/CHUNKS
#   5. encode           --stage encode     (merges the residual chunks, writes OUT.wtex)
#
# Each stage starts when the one before succeeded (afterok). A failed or preempted task is run
# again with the same command (`sbatch` the printed line, or --requeue): a chunk's file is
# written under a temporary name and renamed, so it is there whole or not at all, and a rerun of
# a finished chunk writes the same bytes. Resources: WAVETEX_CPUS (default 4) and WAVETEX_MEM
# (default 16G) per task, passed to wavetex as --memory; WAVETEX_BIN (default: wavetex on PATH);
# SBATCH_* environment variables (partition, account, time) as Slurm reads them.
set -euo pipefail
if (($# < 3)); then
  sed -n '2,9p' "$0" >&2
  exit 2
fi
cap=$1 out=$2 work=$3
shift 3
chunks=8
if (($# > 0)) && [[ $1 != -- ]]; then
  chunks=$1
  shift
fi
[[ ${1:-} == -- ]] && shift
bin=${WAVETEX_BIN:-wavetex}
cpus=${WAVETEX_CPUS:-4}
mem=${WAVETEX_MEM:-16G}
mkdir -p "$work"
q() { printf '%q ' "$@"; }
build="$(q "$bin" build "$cap" -o "$out" --work "$work" --memory "$mem" "$@")"
submit() { # submit NAME DEPENDENCY ARRAY COMMAND
  local name=$1 dep=$2 array=$3 cmd=$4
  local args=(--parsable --job-name "wavetex-$name" --cpus-per-task "$cpus" --mem "$mem"
    --output "$work/slurm-$name-%A_%a.log")
  [[ -n $dep ]] && args+=(--dependency "afterok:$dep")
  [[ -n $array ]] && args+=(--array "$array")
  echo "sbatch ${args[*]} --wrap '$cmd'" >&2
  sbatch "${args[@]}" --wrap "$cmd"
}
last=$((chunks - 1))
check=$(submit check "" "" "$(q "$bin" capture check "$cap")")
unwrap=$(submit unwrap "$check" "0-$last" "$build --stage unwrap --chunk \$SLURM_ARRAY_TASK_ID/$chunks")
fit=$(submit fit "$unwrap" "" "$build --stage fit")
residual=$(submit residual "$fit" "0-$last" "$build --stage residual --chunk \$SLURM_ARRAY_TASK_ID/$chunks")
encode=$(submit encode "$residual" "" "$build --stage encode")
echo "submitted: check $check, unwrap $unwrap, fit $fit, residual $residual, encode $encode"
echo "the model will be $out; the jobs' logs are in $work"
