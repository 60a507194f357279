# A Kubernetes Indexed Job that runs `mjslam eval` in shards: pod i (JOB_COMPLETION_INDEX) makes
# the runs whose index is i modulo 3 and writes partial-i-of-3.json on the shared volume; when
# the Job completes, merge the parts:
#
#   kubectl apply -f examples/kubernetes/eval-indexed-job.yaml
#   kubectl wait --for=condition=complete job/mjslam-eval --timeout=1h
#   mjslam eval merge /results/partial-*.json --out out/eval     (where the volume is mounted)
#
# The image is yours: one with the mjslam binary, MuJoCo's libmujoco.so and the scenarios and
# models (e.g. built from this repository with scripts/setup.sh and cargo build --release).
apiVersion: batch/v1
kind: Job
metadata:
  name: mjslam-eval
spec:
  completionMode: Indexed
  completions: 3
  parallelism: 3
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: eval
          image: registry.example/mjslam:latest
          workingDir: /mjslam
          command: ["sh", "-c"]
          args:
            - >-
              mjslam eval scenarios/two_rows.toml --runs 12 --jobs 1
              --shard "$JOB_COMPLETION_INDEX/3" --out /results
          resources:
            requests: { cpu: "1", memory: 1Gi }
          volumeMounts:
            - { name: results, mountPath: /results }
      volumes:
        - name: results
          persistentVolumeClaim: { claimName: mjslam-results }
