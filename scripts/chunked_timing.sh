#!/usr/bin/env bash
# Wall time and peak memory of a chunked build run as separate processes, as a job array would:
#   scripts/chunked_timing.sh BIN CAPTURE OUT.wtex WORK N P [BUILD ARGS...]
# N chunks per chunked stage, at most P processes at once. Prints per stage its wall time and the
# largest peak RSS of its processes (GNU time), then the total. Needs /usr/bin/time (Debian: `time`).
set -euo pipefail
bin=$1 cap=$2 out=$3 work=$4 n=$5 p=$6
shift 6
rm -rf "$work" && mkdir -p "$work"
total_start=$(date +%s.%N)
stage() { # stage NAME [chunk args...]
  local name=$1; shift
  /usr/bin/time -v "$bin" build "$cap" -o "$out" --quiet --work "$work" --stage "$name" "$@" "${extra[@]}" \
    2> "$work/$name$(echo "$*" | tr -c 'a-z0-9' '_').time"
}
extra=("$@")
for name in unwrap fit residual encode; do
  t0=$(date +%s.%N)
  if [[ $name == unwrap || $name == residual ]]; then
    for ((i = 0; i < n; i++)); do
      stage "$name" --chunk "$i/$n" &
      while (($(jobs -rp | wc -l) >= p)); do wait -n; done
    done
    wait
  else
    stage "$name"
  fi
  t1=$(date +%s.%N)
  peak=$(cat "$work/$name"*.time | awk '/Maximum resident/{if ($6 > m) m = $6} END {printf "%.0f", m/1024}')
  printf '%-9s wall %7.1f s  peak_MB %s\n' "$name" "$(echo "$t1 - $t0" | bc)" "$peak"
done
printf 'total     wall %7.1f s  bytes %s  (N=%s, P=%s)\n' "$(echo "$(date +%s.%N) - $total_start" | bc)" "$(stat -c %s "$out")" "$n" "$p"
