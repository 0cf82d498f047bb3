#!/usr/bin/env bash
# One task of a sharded ilcsweep study: task I of an array of N runs shard I/N (ilcsweep reads
# SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_MIN and SLURM_ARRAY_TASK_COUNT itself).
#
#   sbatch --array=1-N [--gres=gpu:1] scripts/slurm/ilcsweep-array.sbatch DIR run|sweep ARGS...
#
# Shard I goes to DIR/shard-I. Re-running a task (after a failure, a pre-emption or a time
# limit) resumes its shard where it stopped; a task whose shard is complete does nothing.
# scripts/slurm/submit.sh submits this array and the merge after it. The binary is $ILCSWEEP,
# else `ilcsweep` on the PATH.
#SBATCH --job-name=ilcsweep
#SBATCH --output=ilcsweep-%A_%a.out
#SBATCH --cpus-per-task=2
#SBATCH --requeue
set -euo pipefail
dir=$1
shift
bin=${ILCSWEEP:-ilcsweep}
out="$dir/shard-$SLURM_ARRAY_TASK_ID"
mkdir -p "$dir"
if [ -f "$out/manifest.json" ]; then
  if grep -q '"status": "complete"' "$out/manifest.json"; then
    echo "shard $SLURM_ARRAY_TASK_ID: already complete in $out"
    exit 0
  fi
  exec "$bin" "$1" --resume "$out" -q
fi
exec "$bin" "$@" --out "$out" -q
