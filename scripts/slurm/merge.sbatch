#!/usr/bin/env bash
# The merge after a sharded study: joins DIR/shard-* into DIR/merged (ilcsweep merge checks
# that they are one study, disjoint and complete). Submitted by scripts/slurm/submit.sh with
# --dependency=afterok on the array, so it runs only once every shard succeeded.
#
#   sbatch --dependency=afterok:JOBID scripts/slurm/merge.sbatch DIR
#SBATCH --job-name=ilcsweep-merge
#SBATCH --output=ilcsweep-merge-%j.out
#SBATCH --cpus-per-task=1
set -euo pipefail
dir=$1
bin=${ILCSWEEP:-ilcsweep}
exec "$bin" merge "$dir"/shard-* --out "$dir/merged" --force -q
