#!/usr/bin/env bash
# scripts/device-check.sh OUT: what to run the day a real GPU is available (docs/gpu.md,
# "Device check"). Writes OUT/device-check.json and OUT/device-check.md, plus every command's
# output in OUT/*.txt. Steps:
#   1. `ilcsweep devices`: the adapters, the one chosen, and its numerics probe (one dispatch:
#      log(1 - k*2^-24) for k = 1..8, whether fma and a*b+c fuse);
#   2. `ilcsweep check --arms 256` (GPU vs f64 CPU vs f32 CPU) on the paper preset, with
#      measurement noise, with a sine disturbance, and with direct torque at 4 substeps;
#   3. throughput at 16,384, 131,072 and 262,144 arms (`ilcsweep bench` where it exists, else
#      `ilcsweep run --backend gpu --verify 0`).
# Under 5 minutes on an H100. On a CPU adapter (lavapipe: CI runs this script) the workload is
# shortened (T = 1 s: 3 trials in the checks, 1 trial in the throughput runs, GPU engine only)
# so that it adds under 2 minutes.
# A check beyond tolerance is recorded, not fatal (the paper preset over many trials is
# ill-conditioned, docs/gpu.md); the script fails only if a command cannot run at all.
# ILCSWEEP_BIN overrides the binary (default target/release/ilcsweep, built if missing);
# ILCSWEEP_ADAPTER / --adapter choose the adapter as for every command.
set -euo pipefail
OUT=${1:?usage: scripts/device-check.sh OUT}
cd "$(dirname "$0")/.."
BIN=${ILCSWEEP_BIN:-target/release/ilcsweep}
if [ ! -x "$BIN" ]; then
  cargo build --release --quiet
fi
mkdir -p "$OUT"
t_start=$(date +%s)

json_str() { # a JSON string literal of $1
  printf '"%s"' "$(printf '%s' "$1" | sed 's/\\/\\\\/g; s/"/\\"/g' | tr -d '\n\r')"
}

# 1. devices
"$BIN" devices >"$OUT/devices.txt" 2>&1
use_line=$(grep '^the GPU engine would use: ' "$OUT/devices.txt" || true)
if [ -z "$use_line" ]; then
  echo "device-check: no usable GPU adapter:" >&2
  cat "$OUT/devices.txt" >&2
  exit 1
fi
index=$(printf '%s' "$use_line" | sed 's/^the GPU engine would use: \([0-9]*\) .*/\1/')
row=$(grep "^$index | " "$OUT/devices.txt" | head -1)
adapter_name=$(printf '%s' "$row" | awk -F' [|] ' '{print $2}')
adapter_type=$(printf '%s' "$row" | awk -F' [|] ' '{print $4}')
numerics=$(grep '^numerics of adapter ' "$OUT/devices.txt" || echo "numerics: not reported")
fused=$(printf '%s' "$numerics" | sed -n 's/.*fma fused: \([a-z]*\).*/\1/p')
contracted=$(printf '%s' "$numerics" | sed -n 's/.*a\*b+c contracted: \([a-z]*\).*/\1/p')
logs=$(printf '%s' "$numerics" | sed -n 's/.*for k = \(.*\) (exact.*/\1/p')

if [ "$adapter_type" = "Cpu" ]; then
  mode=short
  check_sets=(--trials 3 --set sim.t_end=1)
  bench_sets=(--trials 1 --set sim.t_end=1)
else
  mode=full
  check_sets=(--trials 3)
  bench_sets=(--trials 1)
fi

# 2. checks
names=(paper noise sine direct-4-substeps)
extra_paper=()
extra_noise=(--set plant.noise_q=0.001 --set plant.noise_qd=0.01)
extra_sine=(--set "plant.disturbance.amplitude=[0.5,0.2]" --set plant.disturbance.omega=2)
extra_direct=(--set controller.kind=direct --set sim.substeps=4)
checks_json=""
checks_md=""
for name in "${names[@]}"; do
  case $name in
    paper) extra=("${extra_paper[@]+"${extra_paper[@]}"}") ;;
    noise) extra=("${extra_noise[@]}") ;;
    sine) extra=("${extra_sine[@]}") ;;
    direct-4-substeps) extra=("${extra_direct[@]}") ;;
  esac
  t0=$(date +%s.%N)
  set +e
  "$BIN" check --arms 256 "${check_sets[@]}" "${extra[@]+"${extra[@]}"}" >"$OUT/check-$name.txt" 2>&1
  rc=$?
  set -e
  t1=$(date +%s.%N)
  secs=$(awk -v a="$t0" -v b="$t1" 'BEGIN{printf "%.1f", b-a}')
  verdict=$(tail -1 "$OUT/check-$name.txt")
  if [ $rc -ne 0 ] && ! grep -q 'beyond tolerance\|diverge\|disagree' "$OUT/check-$name.txt"; then
    echo "device-check: check $name could not run:" >&2
    cat "$OUT/check-$name.txt" >&2
    exit 1
  fi
  ok=$([ $rc -eq 0 ] && echo true || echo false)
  checks_json+="${checks_json:+,}{\"name\":$(json_str "$name"),\"args\":$(json_str "${check_sets[*]} ${extra[*]+"${extra[*]}"}"),\"within_tolerance\":$ok,\"seconds\":$secs,\"verdict\":$(json_str "$verdict")}"
  checks_md+="| $name | $ok | $secs | $verdict |"$'\n'
done

# 3. throughput
if "$BIN" bench --help >/dev/null 2>&1; then
  have_bench=true
else
  have_bench=false
fi
bench_json=""
bench_md=""
for arms in 16384 131072 262144; do
  dir="$OUT/run-$arms"
  t0=$(date +%s.%N)
  if $have_bench; then
    "$BIN" bench --arms "$arms" "${bench_sets[@]}" >"$OUT/bench-$arms.txt" 2>&1
    rate=$(grep -o '[0-9.e+]* arm-steps/s' "$OUT/bench-$arms.txt" | head -1 | cut -d' ' -f1)
  else
    "$BIN" run --arms "$arms" "${bench_sets[@]}" --backend gpu --verify 0 -q --out "$dir" >"$OUT/bench-$arms.txt" 2>&1
    rate=$(grep -o '"arm_steps_per_s": *[0-9.e+-]*' "$dir/manifest.json" | head -1 | sed 's/.*: *//')
    flight=$(grep -o '"arms_in_flight": *[0-9]*' "$dir/manifest.json" | head -1 | sed 's/.*: *//')
    rm -rf "$dir"
  fi
  t1=$(date +%s.%N)
  secs=$(awk -v a="$t0" -v b="$t1" 'BEGIN{printf "%.1f", b-a}')
  bench_json+="${bench_json:+,}{\"arms\":$arms,\"arm_steps_per_s\":${rate:-null},\"arms_in_flight\":${flight:-null},\"seconds\":$secs}"
  rate_md=$(awk -v r="${rate:-0}" 'BEGIN{printf "%.3g", r}')
  bench_md+="| $arms | $rate_md | ${flight:-?} | $secs |"$'\n'
done

t_end=$(date +%s)
total=$((t_end - t_start))
version=$("$BIN" --version)
cat >"$OUT/device-check.json" <<EOF
{
  "tool": $(json_str "$version"),
  "date_utc": $(json_str "$(date -u +%Y-%m-%dT%H:%M:%SZ)"),
  "adapter": {"index": $index, "name": $(json_str "$adapter_name"), "type": $(json_str "$adapter_type")},
  "mode": "$mode",
  "numerics": {"fma_fused": $(json_str "$fused"), "mul_add_contracted": $(json_str "$contracted"), "log_1_minus_k_2^-24": $(json_str "$logs")},
  "checks": [$checks_json],
  "throughput_via": "$($have_bench && echo bench || echo run)",
  "throughput": [$bench_json],
  "seconds": $total
}
EOF
cat >"$OUT/device-check.md" <<EOF
# Device check

$version, $(date -u +%Y-%m-%dT%H:%M:%SZ), adapter $index: $adapter_name ($adapter_type), $mode workload, $total s.

$numerics

## ilcsweep check --arms 256 (${check_sets[*]})

| case | within tolerance | s | verdict |
|---|---|---|---|
$checks_md
## Throughput (${bench_sets[*]}, via $($have_bench && echo "bench" || echo "run --backend gpu --verify 0"))

| arms | arm-steps/s | arms in flight | s |
|---|---|---|---|
$bench_md
Details: devices.txt, check-*.txt, bench-*.txt beside this file.
EOF
echo "device-check: $mode workload on adapter $index ($adapter_name) in $total s: $OUT/device-check.md"
