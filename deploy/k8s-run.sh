#!/usr/bin/env bash
# A chunked wavetex build on Kubernetes: the four stages of deploy/k8s-indexed-job.yaml applied
# in order, each waited for (Kubernetes has no dependencies between Jobs).
#
#   CLAIM=wavetex-data IMAGE=registry/wavetex:latest deploy/k8s-run.sh CAPTURE OUTPUT WORK [CHUNKS]
#
# CAPTURE, OUTPUT and WORK are paths inside the volume (mounted at /data). Optional: PARALLELISM
# (default CHUNKS), MEMORY (default 16Gi), CPUS (default 4), BUILD_OPTIONS, TIMEOUT (default
# 24h per stage). Needs kubectl and envsubst (gettext). A finished stage's Job is deleted before
# the next one starts; rerunning the script after a failure reruns every stage, and the chunks
# whose files are there are rewritten with the same bytes.
set -euo pipefail
if (($# < 3)); then
  sed -n '2,6p' "$0" >&2
  exit 2
fi
export CAPTURE=$1 OUTPUT=$2 WORK=$3 CHUNKS=${4:-8}
export PARALLELISM=${PARALLELISM:-$CHUNKS} MEMORY=${MEMORY:-16Gi} CPUS=${CPUS:-4}
export BUILD_OPTIONS=${BUILD_OPTIONS:-} CLAIM=${CLAIM:?set CLAIM to the volume claim} IMAGE=${IMAGE:?set IMAGE}
here=$(cd "$(dirname "$0")" && pwd)
vars='${STAGE} ${COMPLETIONS} ${CHUNKS} ${PARALLELISM} ${IMAGE} ${CLAIM} ${CAPTURE} ${OUTPUT} ${WORK} ${MEMORY} ${CPUS} ${BUILD_OPTIONS}'
for STAGE in unwrap fit residual encode; do
  export STAGE
  case $STAGE in unwrap | residual) export COMPLETIONS=$CHUNKS ;; *) export COMPLETIONS=1 ;; esac
  kubectl delete job "wavetex-$STAGE" --ignore-not-found
  envsubst "$vars" < "$here/k8s-indexed-job.yaml" | kubectl apply -f -
  kubectl wait --for=condition=complete --timeout="${TIMEOUT:-24h}" "job/wavetex-$STAGE"
done
echo "the model is /data/$OUTPUT in claim $CLAIM"
