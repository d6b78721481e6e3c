#!/usr/bin/env bash
# Peak memory and wall time of one build: scripts/peak_memory.sh BIN CAPTURE OUT.wtex [BUILD ARGS...]
# Prints "CAPTURE ARGS peak_MB N wall M:SS bytes B" (GNU time's maximum resident set size);
# the full `time -v` report is left in OUT.wtex.time. Needs /usr/bin/time (Debian: `time`).
set -euo pipefail
bin=$1 cap=$2 out=$3
shift 3
/usr/bin/time -v "$bin" build "$cap" -o "$out" --quiet "$@" 2> "$out.time"
echo "$(basename "$cap") $* peak_MB $(awk '/Maximum resident/{printf "%.0f", $6/1024}' "$out.time")" \
  "wall $(awk '/Elapsed/{print $8}' "$out.time") bytes $(stat -c %s "$out")"
