#!/usr/bin/env bash
# Submits a sharded ilcsweep study to Slurm: a job array of N tasks (one shard each) and the
# merge, chained with --dependency=afterok. A tune is a chain instead: each round is an array
# of N tasks (scripts/slurm/tune-array.sbatch) followed by scripts/slurm/tune-next.sbatch, which
# submits the next round's array and itself again, or writes the tune's outputs in DIR/tune once
# the race is over.
#
#   scripts/slurm/submit.sh [--gpus] [--wait] [-- SBATCH-OPTIONS...] N DIR run|sweep|tune ARGS...
#
#   --gpus  one GPU per task (--gres=gpu:1; ilcsweep then runs on the GPU Slurm gives it);
#           without it the tasks run on CPU nodes (--backend auto falls back to the CPU engine).
#   --wait  returns when the merge has finished (sbatch --wait), with its exit code; for a tune,
#           when the chain has ended (0 once DIR/tune/manifest.json says complete).
#   SBATCH-OPTIONS (after --, up to N) go to both sbatch calls: --partition, --time, --account...
#
# Prints the two job ids. Watch with `squeue -j ID`, `sacct -j ID`; re-run a failed task I with
# `sbatch --array=I scripts/slurm/ilcsweep-array.sbatch DIR run|sweep ARGS...` (it resumes),
# then `sbatch scripts/slurm/merge.sbatch DIR`.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
gres=() wait=() extra=()
while [ $# -gt 0 ]; do
  case $1 in
    --gpus) gres=(--gres=gpu:1); shift ;;
    --wait) wait=(--wait); shift ;;
    --) shift; while [ $# -gt 0 ] && ! [[ $1 =~ ^[0-9]+$ ]]; do extra+=("$1"); shift; done ;;
    *) break ;;
  esac
done
if [ $# -lt 3 ] || ! [[ $1 =~ ^[0-9]+$ ]] || [ "$1" -lt 1 ]; then
  echo "usage: submit.sh [--gpus] [--wait] [-- SBATCH-OPTIONS...] N DIR run|sweep|tune ARGS..." >&2
  exit 2
fi
n=$1 dir=$(realpath -m "$2")
shift 2
mkdir -p "$dir"
if [ "$1" = tune ]; then
  array=$(sbatch --parsable "${extra[@]}" "${gres[@]}" --chdir="$dir" --array=1-"$n" \
    "$here/tune-array.sbatch" "$dir" "$@")
  next=$(sbatch --parsable "${extra[@]}" --chdir="$dir" --dependency=afterok:"$array" \
    --kill-on-invalid-dep=yes "$here/tune-next.sbatch" "$here" "$n" "$dir" \
    "${extra[@]}" "${gres[@]}" -- "$@")
  echo "round 1: array job $array ($n shards into $dir/tune), then job $next (the next round, or the outputs)"
  [ ${#wait[@]} = 0 ] && exit 0
  # The chain keeps a job named ilcsweep-tune queued until its last job has ended.
  while squeue -h -u "$(id -un)" -n ilcsweep-tune -o %i 2>/dev/null | grep -q .; do sleep 2; done
  grep -q '"status": "complete"' "$dir/tune/manifest.json" 2>/dev/null || {
    echo "submit.sh: the tune's chain ended before the tune was complete (see $dir/ilcsweep-tune-*.out)" >&2
    exit 1
  }
  exit 0
fi
array=$(sbatch --parsable "${extra[@]}" "${gres[@]}" --chdir="$dir" --array=1-"$n" \
  "$here/ilcsweep-array.sbatch" "$dir" "$@")
echo "array job $array: $n shards into $dir/shard-1 … $dir/shard-$n"
merge=$(sbatch --parsable "${extra[@]}" "${wait[@]}" --chdir="$dir" \
  --dependency=afterok:"$array" --kill-on-invalid-dep=yes "$here/merge.sbatch" "$dir")
echo "merge job $merge: $dir/merged once every shard succeeded"
