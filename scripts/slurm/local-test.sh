#!/usr/bin/env bash
# A real single-host Slurm, started as root: munged, slurmctld and slurmd with a one-node
# slurm.conf naming this host. It submits a study as a 4-task job array with the dependent
# merge (scripts/slurm/submit.sh), waits for both, runs the same study unsharded, compares the
# two; then does the same for a tune (a chain of 3-task arrays, one per round, and the job that
# writes its outputs); and stops the daemons it started, by their PIDs.
#
#   scripts/slurm/local-test.sh OUT      → OUT/merged (the merge), OUT/single (unsharded),
#                                          OUT/tune/tune (the sharded tune), OUT/tune-single
#
# Needs root and Debian's slurm-wlm and munge (installed here if missing). Where they cannot be
# had, it prints one line saying why and exits 0. ILCSWEEP is the binary (default:
# target/release/ilcsweep).
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
out=$(realpath -m "${1:?usage: local-test.sh OUT}")
bin=$(realpath "${ILCSWEEP:-$root/target/release/ilcsweep}")
skip() { echo "local-test.sh: skipped: $*"; exit 0; }
[ "$(id -u)" = 0 ] || skip "needs root to start munged, slurmctld and slurmd"
if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  command -v apt-get >/dev/null || skip "no slurm-wlm and munge, and no apt-get to install them"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null 2>&1 \
    || { apt-get update -qq >/dev/null 2>&1 && DEBIAN_FRONTEND=noninteractive \
         apt-get install -y -qq slurm-wlm munge >/dev/null 2>&1; } \
    || skip "apt-get could not install slurm-wlm and munge"
fi
[ -x "$bin" ] || { echo "local-test.sh: no binary $bin (cargo build --release)" >&2; exit 1; }

rm -rf "$out"
mkdir -p "$out"
state=$(mktemp -d /tmp/ilcsweep-slurm.XXXXXX)
chmod 755 "$state"
pids=()
stop() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  for p in "${pids[@]}"; do
    for _ in $(seq 50); do kill -0 "$p" 2>/dev/null || break; sleep 0.1; done
  done
  rm -rf "$state"
}
trap stop EXIT

# munge: a key of our own and munged on a socket of our own.
mkdir -p "$state/munge"
dd if=/dev/urandom of="$state/munge/munge.key" bs=1024 count=1 status=none
chown -R munge:munge "$state/munge"
chmod 711 "$state/munge"
chmod 400 "$state/munge/munge.key"
sock="$state/munge/munge.socket"
runuser -u munge -- munged --key-file="$state/munge/munge.key" --socket="$sock" \
  --pid-file="$state/munge/munged.pid" --log-file="$state/munge/munged.log" \
  --seed-file="$state/munge/munged.seed"
for _ in $(seq 50); do [ -s "$state/munge/munged.pid" ] && break; sleep 0.1; done
pids+=("$(cat "$state/munge/munged.pid")")

host=$(hostname -s)
cpus=$(nproc)
mem=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 1024 ))
mkdir -p "$state/spool" "$state/ctld"
cat > "$state/slurm.conf" <<CONF
ClusterName=ilcsweep-local
SlurmctldHost=$host
SlurmUser=root
AuthType=auth/munge
AuthInfo=socket=$sock
CredType=cred/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
SlurmctldPidFile=$state/slurmctld.pid
SlurmdPidFile=$state/slurmd.pid
SlurmdSpoolDir=$state/spool
StateSaveLocation=$state/ctld
SlurmctldLogFile=$state/slurmctld.log
SlurmdLogFile=$state/slurmd.log
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=local Nodes=ALL Default=YES MaxTime=INFINITE State=UP OverSubscribe=YES
CONF
export SLURM_CONF="$state/slurm.conf"
slurmctld -f "$SLURM_CONF"
for _ in $(seq 50); do [ -s "$state/slurmctld.pid" ] && break; sleep 0.1; done
pids+=("$(cat "$state/slurmctld.pid")")
slurmd -f "$SLURM_CONF"
for _ in $(seq 50); do [ -s "$state/slurmd.pid" ] && break; sleep 0.1; done
pids+=("$(cat "$state/slurmd.pid")")
for _ in $(seq 100); do
  sinfo -h -o %t 2>/dev/null | grep -qE '^(idle|mix)' && break
  sleep 0.2
done
sinfo -h -o %t | grep -qE '^(idle|mix)' \
  || { echo "local-test.sh: the node did not come up:" >&2; tail -5 "$state/slurmd.log" >&2; exit 1; }
echo "slurm up on $host: munged, slurmctld, slurmd (pids ${pids[*]})"

# The study: a small sweep, on the CPU engine (a shard per task, 1 CPU each).
study=(sweep --grid gamma=50,200 --grid h=0.05,0.1 --arms-per-point 24 --trials 4
       --set sim.t_end=3 --chunk 10 --backend cpu)
export ILCSWEEP="$bin"
t0=$(date +%s)
"$root/scripts/slurm/submit.sh" --wait -- --cpus-per-task=1 4 "$out" "${study[@]}"
echo "array and merge finished in $(( $(date +%s) - t0 )) s"
"$bin" "${study[@]}" -q --out "$out/single" >/dev/null

# same A B FILE...: compares each FILE of A and B byte for byte; fails if one differs.
same() {
  local a=$1 b=$2 f rc=0
  shift 2
  for f in "$@"; do
    if cmp -s "$a/$f" "$b/$f"; then echo "same   $f"; else echo "DIFFER $f"; rc=1; fi
  done
  return $rc
}

status=0
if same "$out/single" "$out/merged" trials.csv summary.csv convergence.csv points.csv best.json report.md; then
  echo "merged (4 Slurm array tasks) = single: byte-identical"
else
  echo "merged and single differ" >&2
  status=1
fi

# The tune: 12 candidates, 3 shards per round, on the CPU engine.
tune=(tune --space gamma=20:400:log --space a=1:2 --candidates 12 --trials 4
      --set sim.t_end=2 --chunk 5 --backend cpu)
t0=$(date +%s)
"$root/scripts/slurm/submit.sh" --wait -- --cpus-per-task=1 3 "$out/tune" "${tune[@]}" \
  || { status=1; tail -3 "$out"/tune/ilcsweep-tune-*.out >&2 || true; }
rounds=$(ls "$out/tune/tune/rounds" 2>/dev/null | wc -l)
echo "tune chain finished in $(( $(date +%s) - t0 )) s ($rounds rounds, each a 3-task array)"
"$bin" "${tune[@]}" -q --out "$out/tune-single" >/dev/null
if same "$out/tune-single" "$out/tune/tune" candidates.csv rounds.csv best.json report.md race.svg convergence.svg; then
  echo "tune (3 Slurm tasks per round) = single tune: byte-identical"
else
  echo "the sharded and the single tune differ" >&2
  status=1
fi
exit $status
