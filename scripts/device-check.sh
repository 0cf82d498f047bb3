#!/usr/bin/env bash
# scripts/device-check.sh OUT [--expect-gpu]: what to run the day a real GPU is available
# (docs/gpu.md, "Device check"). Writes OUT/device-check.json and OUT/device-check.md, plus every
# command's output in OUT/*.txt. With --expect-gpu, a CPU adapter (or none) is a failure (exit 3)
# with the likely cause named (MIG mode, NVIDIA's Vulkan driver file missing, no GPU device in
# the container), and the GPU test suites (tests/it gpu:: and gpu_faults::) run on the device from
# the prebuilt integration-test binary (ILCSWEEP_TEST_BIN, else the newest target/release/deps/it-*;
# `cargo test --release --no-run` builds it). Without it (CI, on lavapipe) a CPU adapter runs the
# short workload below. Steps:
#   1. `ilcsweep devices`: the adapters, the one chosen, and its numerics probe (one dispatch:
#      log(1 - k*2^-24) for k = 1..8, whether fma and a*b+c fuse);
#   2. `ilcsweep check --arms 256` (GPU vs f64 CPU vs f32 CPU) on the paper preset, with
#      measurement noise, with a sine disturbance, and with direct torque at 4 substeps;
#   3. throughput of the GPU engine at 16,384, 131,072 and 262,144 arms, and on a GPU also at
#      1,048,576 (four of the batches the engine sizes for itself on a discrete GPU, 262,144 in
#      flight), 3 timed trials each on a GPU (1 on a CPU adapter) (`ilcsweep bench --engines gpu`
#      where it exists, else `ilcsweep run --backend gpu --verify 0`).
# Under 5 minutes on an H100. On a CPU adapter (lavapipe: CI runs this script) the workload is
# shortened (T = 1 s: 3 trials in the checks, 1 trial in the throughput runs, GPU engine only)
# so that it adds under 2 minutes.
# A check beyond tolerance is recorded, not fatal (the paper preset over many trials is
# ill-conditioned, docs/gpu.md); the script fails only if a command cannot run at all.
# ILCSWEEP_BIN overrides the binary (default target/release/ilcsweep, built if missing);
# ILCSWEEP_ADAPTER / --adapter choose the adapter as for every command.
set -euo pipefail
OUT=${1:?usage: scripts/device-check.sh OUT [--expect-gpu]}
EXPECT_GPU=false
for a in "${@:2}"; do
  case $a in
    --expect-gpu) EXPECT_GPU=true ;;
    *) echo "device-check: unknown argument \`$a\` (usage: scripts/device-check.sh OUT [--expect-gpu])" >&2; exit 2 ;;
  esac
done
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

# Why a machine that should have a GPU shows none (or only a CPU adapter): the likely cause.
gpu_cause() {
  local icd=""
  for d in ${VK_DRIVER_FILES:-} ${VK_ICD_FILENAMES:-} /usr/share/vulkan/icd.d/nvidia_icd.json \
    /etc/vulkan/icd.d/nvidia_icd.json /usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json; do
    if [ -f "$d" ]; then icd=$d; break; fi
  done
  if ! ls /dev/nvidia0 /dev/dri/renderD* >/dev/null 2>&1; then
    echo "no GPU device in this container (neither /dev/nvidia0 nor /dev/dri/renderD*): start it with the GPU passed through (docker --gpus all, or --device)"
  elif command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=mig.mode.current --format=csv,noheader 2>/dev/null | grep -qi enabled; then
    echo "the GPU is in MIG mode, and Vulkan does not enumerate MIG instances: disable MIG (nvidia-smi -i 0 -mig 0, as root, then reset the GPU) or use a GPU without it"
  elif [ -e /dev/nvidia0 ] && [ -z "$icd" ]; then
    echo "NVIDIA's Vulkan driver file (nvidia_icd.json) is missing: the container has the compute driver only; run it with NVIDIA_DRIVER_CAPABILITIES=all (or graphics), or set VK_DRIVER_FILES to the driver's nvidia_icd.json"
  elif ! ldconfig -p 2>/dev/null | grep -q 'libvulkan.so.1'; then
    echo "no Vulkan loader (libvulkan.so.1): install libvulkan1 or carry it (docs/gpu.md)"
  else
    echo "a GPU device and a Vulkan driver file ($icd) are there but the driver offers no adapter: check that the driver's user-space libraries match the kernel module (nvidia-smi), and VK_LOADER_DEBUG=all for the loader's view"
  fi
}

expect_gpu_fail() { # $1: what was found
  local cause
  cause=$(gpu_cause)
  echo "device-check: --expect-gpu, but $1; likely cause: $cause" >&2
  printf '{"expect_gpu": true, "passed": false, "found": %s, "likely_cause": %s}\n' \
    "$(json_str "$1")" "$(json_str "$cause")" >"$OUT/device-check.json"
  exit 3
}

# 1. devices
set +e
"$BIN" devices >"$OUT/devices.txt" 2>&1
set -e
use_line=$(grep '^the GPU engine would use: ' "$OUT/devices.txt" || true)
if [ -z "$use_line" ]; then
  if $EXPECT_GPU; then
    expect_gpu_fail "no usable adapter ($(tr '\n' ' ' <"$OUT/devices.txt" | cut -c1-300))"
  fi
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

if [ "$adapter_type" = "Cpu" ] && $EXPECT_GPU; then
  expect_gpu_fail "the engine would use a CPU adapter, $adapter_name"
fi
if [ "$adapter_type" = "Cpu" ]; then
  mode=short
  check_sets=(--trials 3 --set sim.t_end=1)
  bench_sets=(--trials 1 --set sim.t_end=1)
else
  mode=full
  check_sets=(--trials 3)
  bench_sets=(--trials 3)
fi

# 1b. the GPU test suites, on the device (--expect-gpu; CI runs them itself before this script)
tests_json='"not run (without --expect-gpu)"'
tests_md="not run (without --expect-gpu)"
if $EXPECT_GPU; then
  TEST_BIN=${ILCSWEEP_TEST_BIN:-$(ls -t target/release/deps/it-* 2>/dev/null | grep -v '\.d$' | head -1 || true)}
  if [ -z "$TEST_BIN" ] || [ ! -x "$TEST_BIN" ]; then
    echo "device-check: --expect-gpu runs the GPU test suites, but there is no integration-test binary: build it with \`cargo test --release --no-run\` and carry target/release/deps/it-* (or set ILCSWEEP_TEST_BIN)" >&2
    exit 3
  fi
  set +e
  ILCSWEEP_REQUIRE_GPU=1 "$TEST_BIN" gpu:: gpu_faults:: >"$OUT/gpu-tests.txt" 2>&1
  rc=$?
  set -e
  summary=$(grep '^test result:' "$OUT/gpu-tests.txt" | tail -1)
  tests_json="{\"passed\": $([ $rc -eq 0 ] && echo true || echo false), \"result\": $(json_str "$summary")}"
  tests_md="$summary (gpu-tests.txt)"
  if [ $rc -ne 0 ]; then
    echo "device-check: the GPU test suites failed on $adapter_name: $summary (see $OUT/gpu-tests.txt)" >&2
    exit 1
  fi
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
bench_arms=(16384 131072 262144)
if [ "$mode" = full ]; then
  bench_arms+=(1048576)
fi
for arms in "${bench_arms[@]}"; do
  dir="$OUT/run-$arms"
  t0=$(date +%s.%N)
  if $have_bench; then
    "$BIN" bench --engines gpu --arms "$arms" "${bench_sets[@]}" >"$OUT/bench-$arms.txt" 2>&1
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
  "expect_gpu": $EXPECT_GPU,
  "gpu_tests": $tests_json,
  "static_cost": "not measured (issue 28, item 1: not implemented yet)",
  "busy_fraction": "not measured (issue 28, item 3: no timestamp queries yet)",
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

GPU test suites: $tests_md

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
