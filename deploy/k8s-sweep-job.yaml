# A trikepilot sweep as a Kubernetes Indexed Job: each pod runs one shard.
# `--shard auto` reads the pod's JOB_COMPLETION_INDEX (set by Kubernetes)
# and TRIKEPILOT_SHARD_COUNT (set below: keep it equal to `completions`).
# Rows go to the shared volume as runs-K-of-N.jsonl; merge them when the
# Job is complete (docs/robustness.md):
#
#     kubectl apply -f deploy/k8s-sweep-job.yaml
#     kubectl wait --for=condition=complete job/trikepilot-sweep --timeout=2h
#     # then, in a pod with the volume mounted (or after copying the files out):
#     trikepilot sweep merge /results/runs-*-of-8.jsonl \
#       --spec /opt/trikepilot/sweeps/field-rtk.toml --out runs.jsonl --report report
#
# The image holds the binary at /usr/local/bin/trikepilot and the
# repository's sweeps/ and missions/ under /opt/trikepilot (deploy/Dockerfile).
apiVersion: batch/v1
kind: Job
metadata:
  name: trikepilot-sweep
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimit: 4
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: sweep
          image: trikepilot:latest
          workingDir: /results
          # With --shard auto and no --out, the rows go to runs-K-of-N.jsonl.
          args:
            - trikepilot
            - sweep
            - /opt/trikepilot/sweeps/field-rtk.toml
            - --shard
            - auto
            - --threads
            - "2"
            - --quiet
          env:
            - name: TRIKEPILOT_SHARD_COUNT
              value: "8"
          resources:
            requests:
              cpu: "2"
              memory: 1Gi
            limits:
              memory: 2Gi
          volumeMounts:
            - name: results
              mountPath: /results
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: trikepilot-sweep-results
---
# The shared volume the shards write to (ReadWriteMany: several nodes).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: trikepilot-sweep-results
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 5Gi
