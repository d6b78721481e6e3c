# One stage of a chunked wavetex build as a Kubernetes Job (deploy/k8s-run.sh applies the four
# stages in order and waits for each). The chunked stages (unwrap, residual) are Indexed Jobs of
# ${CHUNKS} completions, ${PARALLELISM} pods at once: each pod's JOB_COMPLETION_INDEX is its chunk.
# The merges (fit, encode) are one pod each. Every pod mounts the same ReadWriteMany volume
# (claim ${CLAIM}) holding the capture, the work folder and the model.
#
# Variables (envsubst): STAGE, COMPLETIONS (CHUNKS for unwrap/residual, 1 otherwise), CHUNKS,
# PARALLELISM, IMAGE (an image with `wavetex` on its PATH), CLAIM, CAPTURE, OUTPUT, WORK (paths
# inside /data), MEMORY (the pod's memory limit, passed to wavetex as --memory), CPUS,
# BUILD_OPTIONS (further `wavetex build` options, the same for every stage).
apiVersion: batch/v1
kind: Job
metadata:
  name: wavetex-${STAGE}
  labels:
    app: wavetex
    wavetex-stage: ${STAGE}
spec:
  completionMode: Indexed
  completions: ${COMPLETIONS}
  parallelism: ${PARALLELISM}
  # A failed pod is retried; a chunk's file is written under a temporary name and renamed, and a
  # rerun writes the same bytes, so retries are safe.
  backoffLimitPerIndex: 3
  template:
    metadata:
      labels:
        app: wavetex
        wavetex-stage: ${STAGE}
    spec:
      restartPolicy: Never
      containers:
        - name: wavetex
          image: ${IMAGE}
          command: ["/bin/sh", "-c"]
          args:
            - |
              set -e
              chunk=""
              case "${STAGE}" in
                unwrap|residual) chunk="--chunk $JOB_COMPLETION_INDEX/${CHUNKS}" ;;
              esac
              exec wavetex build "/data/${CAPTURE}" -o "/data/${OUTPUT}" --work "/data/${WORK}" \
                --memory ${MEMORY} --stage ${STAGE} $chunk ${BUILD_OPTIONS}
          resources:
            requests:
              cpu: "${CPUS}"
              memory: ${MEMORY}
            limits:
              memory: ${MEMORY}
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: ${CLAIM}
