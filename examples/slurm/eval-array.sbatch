#!/bin/bash
# A Slurm job array that runs `mjslam eval` in shards: task i of N makes the runs whose index is
# i modulo N and writes partial-i-of-N.json; merge them when the array is done:
#
#   sbatch --wait --array=0-2 examples/slurm/eval-array.sbatch
#   mjslam eval merge out/eval-parts/partial-*.json --out out/eval
#
# Settings come from the environment (sbatch --export=ALL passes them on): MJSLAM (the binary),
# SCENARIO, RUNS, DURATION (optional), OUT (the folder of the parts, shared by all nodes).
#SBATCH --job-name=mjslam-eval
#SBATCH --cpus-per-task=1
#SBATCH --output=mjslam-eval-%a.out
set -euo pipefail
mjslam=${MJSLAM:-mjslam}
shards=${SLURM_ARRAY_TASK_COUNT:?run this as a job array (sbatch --array=0-N)}
args=(eval "${SCENARIO:-scenarios/two_rows.toml}" --runs "${RUNS:-12}"
      --jobs "${SLURM_CPUS_PER_TASK:-1}" --shard "$SLURM_ARRAY_TASK_ID/$shards"
      --out "${OUT:-out/eval-parts}")
[ -n "${DURATION:-}" ] && args+=(--duration "$DURATION")
exec "$mjslam" "${args[@]}"
