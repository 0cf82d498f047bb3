#!/usr/bin/env bash
# Submits a sharded ilcsweep study to Slurm: a job array of N tasks (one shard each) and the
# merge, chained with --dependency=afterok.
#
#   scripts/slurm/submit.sh [--gpus] [--wait] [-- SBATCH-OPTIONS...] N DIR run|sweep ARGS...
#
#   --gpus  one GPU per task (--gres=gpu:1; ilcsweep then runs on the GPU Slurm gives it);
#           without it the tasks run on CPU nodes (--backend auto falls back to the CPU engine).
#   --wait  returns when the merge has finished (sbatch --wait), with its exit code.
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
  echo "usage: submit.sh [--gpus] [--wait] [-- SBATCH-OPTIONS...] N DIR run|sweep ARGS..." >&2
  exit 2
fi
n=$1 dir=$(realpath -m "$2")
shift 2
mkdir -p "$dir"
array=$(sbatch --parsable "${extra[@]}" "${gres[@]}" --chdir="$dir" --array=1-"$n" \
  "$here/ilcsweep-array.sbatch" "$dir" "$@")
echo "array job $array: $n shards into $dir/shard-1 … $dir/shard-$n"
merge=$(sbatch --parsable "${extra[@]}" "${wait[@]}" --chdir="$dir" \
  --dependency=afterok:"$array" --kill-on-invalid-dep=yes "$here/merge.sbatch" "$dir")
echo "merge job $merge: $dir/merged once every shard succeeded"
