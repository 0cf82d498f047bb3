#!/usr/bin/env bash
# After a sharded tune's round: once the race is over, writes the tune's outputs in DIR/tune (no
# arm is run); otherwise submits the next round's array (scripts/slurm/tune-array.sbatch) and
# itself after it, with the same options. Submitted by scripts/slurm/submit.sh with
# --dependency=afterok on the round's array, so it runs only once every task succeeded.
#
#   sbatch --dependency=afterok:JOBID scripts/slurm/tune-next.sbatch SCRIPTS N DIR \
#       [SBATCH-OPTIONS...] [--gres=...] -- tune ARGS...
#
# SCRIPTS is this directory (Slurm runs a copy of this file, so it cannot find its siblings).
#SBATCH --job-name=ilcsweep-tune
#SBATCH --output=ilcsweep-tune-next-%j.out
#SBATCH --cpus-per-task=1
set -euo pipefail
here=$1 n=$2 dir=$3
shift 3
opts=()
while [ $# -gt 0 ] && [ "$1" != -- ]; do opts+=("$1"); shift; done
shift
bin=${ILCSWEEP:-ilcsweep}
last=$("$bin" tune --resume "$dir/tune" --dry-run | tail -n 1)
echo "$last"
case $last in
  "next: none"*) exec "$bin" tune --resume "$dir/tune" -q ;;
esac
# Every task of the last array succeeded, so its round is complete: the same "next" twice means
# that something is wrong, not a round to submit again.
if [ "$(cat "$dir/tune-next.txt" 2>/dev/null || true)" = "$last" ]; then
  echo "tune-next: no progress since the last round's array ($last)" >&2
  exit 1
fi
echo "$last" > "$dir/tune-next.txt"
# The array gets the GPU option; this job runs on any node.
next_opts=()
for o in "${opts[@]}"; do [[ $o == --gres=* ]] || next_opts+=("$o"); done
array=$(sbatch --parsable "${opts[@]}" --chdir="$dir" --array=1-"$n" \
  "$here/tune-array.sbatch" "$dir" "$@")
next=$(sbatch --parsable "${next_opts[@]}" --chdir="$dir" --dependency=afterok:"$array" \
  --kill-on-invalid-dep=yes "$here/tune-next.sbatch" "$here" "$n" "$dir" "${opts[@]}" -- "$@")
echo "next round: array job $array, then job $next"
