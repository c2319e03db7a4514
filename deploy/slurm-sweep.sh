#!/bin/bash
# A trikepilot sweep as a Slurm job array: each array task runs one shard
# (`--shard auto` reads SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT).
# Submit from the repository's folder on a shared file system, then merge
# once every task has finished (docs/robustness.md):
#
#     jobid=$(sbatch --parsable deploy/slurm-sweep.sh)
#     sbatch --dependency=afterok:$jobid --wrap \
#       "target/release/trikepilot sweep merge sweep-results/runs-*-of-*.jsonl \
#          --spec sweeps/field-rtk.toml --out runs.jsonl --report report"
#
# SPEC, OUT and TRIKEPILOT override the spec, the results folder and the
# binary; arguments after the script go to `trikepilot sweep` (e.g.
# --worlds 10000, --params my-tuning.parm). Change --array to change the
# number of shards: nothing else depends on it.
#SBATCH --job-name=trikepilot-sweep
#SBATCH --array=0-7
#SBATCH --cpus-per-task=4
#SBATCH --mem=2G
#SBATCH --time=01:00:00
#SBATCH --output=sweep-%A_%a.log
set -euo pipefail
SPEC=${SPEC:-sweeps/field-rtk.toml}
OUT=${OUT:-sweep-results}
TRIKEPILOT=${TRIKEPILOT:-target/release/trikepilot}
: "${SLURM_ARRAY_TASK_ID:?run this as a job array: sbatch deploy/slurm-sweep.sh}"
: "${SLURM_ARRAY_TASK_COUNT:?run this as a job array: sbatch deploy/slurm-sweep.sh}"
mkdir -p "$OUT"
# The file names merge expects; a shard index is 0-based (the array's
# first task id is subtracted when SLURM_ARRAY_TASK_MIN is set).
index=$((SLURM_ARRAY_TASK_ID - ${SLURM_ARRAY_TASK_MIN:-0}))
exec "$TRIKEPILOT" sweep "$SPEC" --shard auto \
  --threads "${SLURM_CPUS_PER_TASK:-1}" \
  --out "$OUT/runs-${index}-of-${SLURM_ARRAY_TASK_COUNT}.jsonl" \
  --quiet "$@"
