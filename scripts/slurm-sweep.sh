#!/usr/bin/env bash
# A sweep split over a Slurm cluster: one array task per shard, then one merge.
#
#   sbatch --array=1-8 scripts/slurm-sweep.sh experiments/table-6.1.toml 8
#   # when every task is done (or: sbatch --dependency=afterok:<jobid> ...):
#   maces merge results-shard-*/table-6.1 --out results/table-6.1 && maces report results/table-6.1
#
# Every seed derives from (experiment seed, variant, trial, agent), so the merged folder
# holds exactly the lines an unsplit `maces run` gives. A task that was cut off resumes
# where it stopped when resubmitted (--resume); finished trials are never run twice.
#SBATCH --job-name=maces-sweep
#SBATCH --cpus-per-task=4
#SBATCH --time=04:00:00
#SBATCH --output=maces-sweep-%A_%a.log
set -euo pipefail
config="${1:?usage: sbatch --array=1-N slurm-sweep.sh CONFIG N}"
shards="${2:?usage: sbatch --array=1-N slurm-sweep.sh CONFIG N}"
k="${SLURM_ARRAY_TASK_ID:?run me as an array job: sbatch --array=1-$shards}"
maces="${MACES:-maces}"   # the maces binary (e.g. target/release/maces)
out="results-shard-$k"
resume=()
if [ -d "$out" ]; then resume=(--resume); fi
exec "$maces" run "$config" --shard "$k/$shards" --threads "${SLURM_CPUS_PER_TASK:-1}" \
  --out "$out" --quiet "${resume[@]}"
