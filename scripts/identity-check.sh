#!/usr/bin/env bash
# Runs one of each study kind (reproduce, run, sweep, tune, shards + merge, an interrupted run
# and its resume, trace --from, plot) with the binary BIN into OUT, on the f64 CPU engines, so
# that two builds can be compared byte for byte:
#
#   scripts/identity-check.sh OLD_BIN /tmp/old
#   scripts/identity-check.sh NEW_BIN /tmp/new
#   scripts/identity-check.sh --compare /tmp/old /tmp/new
#
# The compare step diffs every file; manifests (manifest.json, shard-*.json) are compared as JSON
# with their timings (`timings`, `wall_s`, `engine_s` …), the argv and the working directory
# left out (argv without the binary's path), and it prints which manifest keys were added or
# removed (`manifest_version` and `spec`, added by the typed manifest, are not differences). Chunk states (chunks/*.state,
# kept by shards and resumable studies) hold engine times and are not compared, and a study
# directory's lock file (.ilcsweep.lock, its last writer's PID) is no output.
set -euo pipefail

if [[ "${1:-}" == "--compare" ]]; then
    exec python3 - "$2" "$3" <<'PY'
import json, os, sys, filecmp
a, b = sys.argv[1], sys.argv[2]
TIMING = {"timings", "wall_s", "engine_s", "seconds", "peak_rss_bytes", "arm_steps_per_s",
          "cwd", "elapsed_s", "started"}
# Keys a newer manifest may add (reported, not counted as a difference).
ADDED = {"manifest_version", "spec"}
def norm(v):
    if isinstance(v, dict):
        out = {k: norm(x) for k, x in v.items() if k not in TIMING and k not in ADDED}
        if isinstance(out.get("argv"), list) and out["argv"]:
            out["argv"] = out["argv"][1:]  # the binary's path
        return out
    if isinstance(v, list):
        return [norm(x) for x in v]
    return v
def keys(v, p=""):
    out = set()
    if isinstance(v, dict):
        for k, x in v.items():
            out.add(p + k)
            out |= keys(x, p + k + ".")
    return out
bad = 0
files = 0
states = 0
LOCK = ".ilcsweep.lock"
for root, _, names in os.walk(a):
    for n in sorted(names):
        if n == LOCK:
            continue
        pa = os.path.join(root, n)
        rel = os.path.relpath(pa, a)
        pb = os.path.join(b, rel)
        files += 1
        if not os.path.exists(pb):
            print(f"only in {a}: {rel}"); bad += 1; continue
        if n.endswith(".json") and (n == "manifest.json" or n.startswith("shard-")):
            ja, jb = json.load(open(pa)), json.load(open(pb))
            top = lambda k: k.split(".")[0]
            added = {k for k in keys(jb) - keys(ja)}
            removed = keys(ja) - keys(jb)
            if {top(k) for k in added} <= ADDED and not removed:
                added = {k for k in added if "." not in k}
            if added or removed:
                print(f"{rel}: keys added {sorted(added)}, removed {sorted(removed)}")
            if norm(ja) != norm(jb):
                for k in sorted((set(ja) | set(jb)) - ADDED):
                    if norm(ja.get(k)) != norm(jb.get(k)):
                        print(f"{rel}: `{k}` differs: {json.dumps(norm(ja.get(k)))[:200]} vs {json.dumps(norm(jb.get(k)))[:200]}")
                bad += 1
        elif n.endswith(".state"):
            states += 1  # a committed chunk's state holds its engine time: not compared
        elif not filecmp.cmp(pa, pb, shallow=False):
            print(f"differs: {rel}"); bad += 1
for root, _, names in os.walk(b):
    for n in names:
        if n == LOCK:
            continue
        rel = os.path.relpath(os.path.join(root, n), b)
        if not os.path.exists(os.path.join(a, rel)):
            print(f"only in {b}: {rel}"); bad += 1
print(f"{files - states} files compared ({states} chunk states with engine times left out), {bad} differ")
sys.exit(1 if bad else 0)
PY
fi

# The binary runs from one fixed path, so that the command lines report.md quotes are the same.
mkdir -p /tmp/ilcsweep-identity-check
cp "$1" /tmp/ilcsweep-identity-check/ilcsweep
BIN=/tmp/ilcsweep-identity-check/ilcsweep
OUT=$2
rm -rf "$OUT"
mkdir -p "$OUT"
cd "$OUT"
q=(-q --backend cpu)
small=(--trials 4 --set sim.t_end=2)

"$BIN" reproduce --arms 48 --literal-only "${q[@]}" --out reproduce >/dev/null
"$BIN" run --arms 300 "${small[@]}" "${q[@]}" --out run >/dev/null
"$BIN" run --arms 200 "${small[@]}" --rows parquet --rows-plant --set plant.mismatch=0.1 "${q[@]}" --out run-parquet >/dev/null
"$BIN" sweep --grid gamma=50,100 --grid h=0.02,0.05 --arms-per-point 40 "${small[@]}" "${q[@]}" --out sweep >/dev/null
"$BIN" sweep --grid gamma=50,100,200 --arms-per-point 40 "${small[@]}" --max-diverged 0.05 --objective-over worst --rows none "${q[@]}" --out sweep-worst >/dev/null
"$BIN" tune --space gamma=20:400:log --space h=0.01:0.1 --candidates 8 --first-arms 4 --max-rounds 3 "${small[@]}" "${q[@]}" --out tune >/dev/null
for i in 1 2 3; do
    "$BIN" sweep --grid gamma=50,100 --arms-per-point 50 "${small[@]}" --chunk 16 --shard "$i/3" "${q[@]}" --out "shard$i" >/dev/null
done
"$BIN" merge shard1 shard2 shard3 --out merged -q >/dev/null
# An interrupted run, resumed with a bare --resume (the recorded command).
"$BIN" run --arms 3000 --trials 3 --set sim.t_end=4 --chunk 64 --backend cpu-scalar --out resumed >/dev/null 2>&1 &
pid=$!
sleep 1.5
kill -INT $pid 2>/dev/null || true
wait $pid || true
"$BIN" run --resume resumed -q >/dev/null
"$BIN" run --arms 3000 --trials 3 --set sim.t_end=4 --chunk 64 --backend cpu-scalar -q --out uninterrupted >/dev/null
"$BIN" trace --from run --arm 17 --out trace >/dev/null
"$BIN" plot sweep run --metric tail1 --out plots >/dev/null
"$BIN" run --point sweep#1 --arms 64 "${small[@]}" "${q[@]}" --out point >/dev/null
echo "wrote $OUT"
