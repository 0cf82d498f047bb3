#!/usr/bin/env bash
# One task of a sharded tune's round: task I of an array of N runs shard I/N's part of the first
# round not yet complete in DIR/tune, the tune's directory, which every task shares (ilcsweep reads
# SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_MIN and SLURM_ARRAY_TASK_COUNT itself).
#
#   sbatch --array=1-N [--gres=gpu:1] scripts/slurm/tune-array.sbatch DIR tune ARGS...
#
# The first task to start creates the tune in DIR/tune; the others, and every later round's tasks,
# join it (ilcsweep checks that it is the same tune). A re-run task resumes its part. The
# round's results depend only on (seed, candidate, arm, trial), never on N or on which task ran
# what. scripts/slurm/submit.sh submits this array and scripts/slurm/tune-next.sbatch after it.
#SBATCH --job-name=ilcsweep-tune
#SBATCH --output=ilcsweep-tune-%A_%a.out
#SBATCH --cpus-per-task=2
#SBATCH --requeue
set -euo pipefail
dir=$1
shift
bin=${ILCSWEEP:-ilcsweep}
exec "$bin" "$@" --out "$dir/tune" -q
