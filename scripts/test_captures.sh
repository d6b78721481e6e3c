#!/usr/bin/env bash
# AV1 reference curves for the captures issue #11 compares on.
#
#   scripts/test_captures.sh OUTDIR
#
# Builds the release binary and the eval_targets example, synthesizes ten captures with
# `wavetex synth` into OUTDIR (different shapes, sizes, bit depths and view counts; a few
# seconds each), then runs scripts/av1_curve.py on them and on the shared fixtures spot-36 and
# spot-36-coarse (../shared/fixtures, skipped with a message when absent). Curves go to
# docs/av1/<capture>.json (the format `wavetex eval --reference` reads); CSVs and logs stay in
# OUTDIR. The torus capture has its mask folder removed, so its curve is scored over the mesh
# silhouette that `wavetex eval` computes (through the eval_targets example).
#
# CPU_USED (default 4) is libaom's speed: 4 reproduces docs/av1-spot36.json at RMSE 5.0 and 3.3
# and keeps the 256 x 256 x 60 capture to minutes on 2 busy cores; 1 (av1_curve.py's default)
# saves another 7-11% of bytes on spot-36 (docs/av1/README.md).
set -euo pipefail
cpu_used="${CPU_USED:-4}"

if [ $# -ne 1 ]; then
    echo "usage: $0 OUTDIR" >&2
    exit 2
fi
repo="$(cd "$(dirname "$0")/.." && pwd)"
mkdir -p "$1"
out="$(cd "$1" && pwd)"
shared="$repo/../shared/fixtures"
cd "$repo"

cargo build --release -q -p wavetex-cli
cargo build --release -q -p wavetex --example eval_targets
bin="$repo/target/release/wavetex"

synth() {  # NAME ARGS...
    local name="$1"
    shift
    if [ ! -f "$out/$name/capture.json" ]; then
        echo "synth $name: $*"
        "$bin" synth "$out/$name" "$@" > "$out/$name.synth.log"
    fi
}

synth blob-256-60 --shape blob --size 256 --views 60
synth torus-128-36-ggx --shape torus --size 128 --views 36 --lobe ggx --ambient 0.05
rm -rf "$out/torus-128-36-ggx/mask" "$out/torus-128-36-ggx/heldout/mask"
synth noisy-192-45-8bit --shape blob --size 192 --views 45 --eight-bit --noise 0.01 --seed 3
# Images rendered from a surface about 8x finer than the 600-triangle mesh it writes.
synth bumpy-128-36-mf600 --shape bumpy --mesh-faces 600 --views 36 --size 128
# Smooth objects with decimated meshes at larger sizes (the flat faces cut inside the surface by
# about a pixel): what `--mesh-refine auto` refines.
synth torus-512-36-mf2000 --shape torus --mesh-faces 2000 --size 512 --views 36 --lobe ggx
synth blob-256-60-mf1500 --shape blob --mesh-faces 1500 --size 256 --views 60
# Two more 8-bit noisy captures of other shapes and noise levels: what `--specular-step auto`
# coarsens (the fit's K_s standard error against the steps tied to keep).
synth noisytorus-160-36-8bit --shape torus --size 160 --views 36 --eight-bit --noise 0.006 --seed 5
# Two specular materials (a glossy second coat over a coarse checker of the surface): what
# `--specular-sharing regions` has to keep apart.
synth twocoat-160-40 --shape blob --size 160 --views 40 --second-coat 0.3,0.06
if [ -f "$shared/spot-36-coarse/mesh.obj" ]; then
    synth spotmesh-160-40 --mesh "$shared/spot-36-coarse/mesh.obj" --size 160 --views 40 --lobe ggx
    synth noisyspot-160-40-8bit --mesh "$shared/spot-36-coarse/mesh.obj" --size 160 --views 40 \
        --lobe ggx --eight-bit --noise 0.003 --seed 7
fi

captures=()
for f in spot-36 spot-36-coarse; do
    if [ -f "$shared/$f/capture.json" ]; then
        captures+=("$shared/$f")
    else
        echo "skipping $f: $shared/$f not found (shared fixtures absent)" >&2
    fi
done
for name in blob-256-60 torus-128-36-ggx noisy-192-45-8bit spotmesh-160-40 bumpy-128-36-mf600 \
    torus-512-36-mf2000 blob-256-60-mf1500 noisytorus-160-36-8bit noisyspot-160-40-8bit \
    twocoat-160-40; do
    [ -f "$out/$name/capture.json" ] && captures+=("$out/$name")
done

mkdir -p docs/av1
for cap in "${captures[@]}"; do
    name="$(basename "$cap")"
    echo "== $name"
    targets=()
    if [ ! -d "$cap/mask" ]; then
        # No mask files: eval's own masks (the mesh silhouette), from the example built above.
        "$repo/target/release/examples/eval_targets" "$cap" "$out/$name.targets" > /dev/null
        targets=(--targets "$out/$name.targets")
    fi
    python3 scripts/av1_curve.py "$cap" "${targets[@]}" --cpu-used "$cpu_used" \
        --label "AV1 (libaom cpu-used $cpu_used)" -o "docs/av1/$name.json" \
        --csv "$out/$name.av1.csv" 2> "$out/$name.av1.log" | tee "$out/$name.av1.txt"
done
