#!/usr/bin/env bash
# Create (once) a local virtualenv with PyWavelets + numpy and run scripts/bench_pywt.py.
# VENV defaults to target/bench-venv (ignored by git).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
venv="${VENV:-$root/target/bench-venv}"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet pywavelets numpy
fi
exec "$venv/bin/python" "$root/scripts/bench_pywt.py"
