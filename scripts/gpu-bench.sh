#!/usr/bin/env bash
# The GPU measurement of BENCHMARKS.md ("GPU (wgpu)"): run it on a machine with a GPU.
#
#   scripts/gpu-bench.sh [OUT_DIR]        # default OUT_DIR: gpu-bench-out
#
# 1. builds the CLI in release with `--features wgpu` (skipped when BURN_COMM names a binary);
# 2. records the machine, the GPU (nvidia-smi where there is one) and the wgpu adapter Burn
#    picked (`CUBECL_WGPU_DEFAULT_DEVICE` chooses another);
# 3. units: every unit's forward + backward on ELEMENTS values (default 10⁷), extension vs the
#    composite reference, on wgpu and on this machine's CPU (flex);
# 4. training: ms per iteration, episodes/s and env steps/s of complex matrix (DIAL) and
#    speaker listener (DIAL) at E = 256, 4 096 and 65 536 parallel episodes, wgpu vs flex;
# 5. population, the networks alone: the networks' training step of P members one
#    by one vs one batched population, E = 256, P = 1, 5, 25, wgpu vs flex
#    (`cargo bench --bench population_step`, built here);
# 6. population training, whole iterations (`burn-comm bench --population`): speaker listener
#    COMA-DIAL and DIAL at E = POP_EPISODES (256), P = 1 and 25 (POP_TRAIN), a single run vs
#    the population, wgpu vs flex (member-iterations/s of P = 25 on wgpu against flex's).
#
# Needs the Vulkan loader (libvulkan1) and the GPU's Vulkan driver; the machine record lists
# the ICD files found, and the adapter line says whether wgpu got the GPU or fell back to
# llvmpipe (software).
#
# On a node without Rust or a network, build the kit on a machine with Rust first
# (scripts/gpu-kit.sh), copy its folder beside the checkout, and run
# `KIT=gpu-kit scripts/gpu-bench.sh OUT_DIR` there: the binaries come from the kit, and the loader from it where the image has none.
#
# Knobs (environment): EPISODES (default 256,4096,65536), ELEMENTS (10000000), EXPERIMENTS
# (complex-matrix,speaker-listener-dial), DEVICES (wgpu,flex), WORK (timed episodes per cell,
# default 65536: 256 iterations at E = 256, 16 at 4 096, 3 at 65 536; at least 3), WARMUP
# (untimed iterations, default 3), BURN_COMM (a built binary), POP_EPISODES (256), POPULATIONS
# (1,5,25; empty: skip step 5), POP_TRAIN (1,25; empty: skip step 6), POP_STEP_BENCH (a built
# population_step bench for step 5, instead of `cargo bench`), KIT (scripts/gpu-kit.sh's folder:
# sets BURN_COMM and POP_STEP_BENCH from it). Everything printed is also
# written under OUT_DIR. After the build, the default plan takes a few minutes on a GPU machine
# (most of it the flex cells at E = 65 536).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-gpu-bench-out}
mkdir -p "$out"
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$PWD/target}
EPISODES=${EPISODES:-256,4096,65536}
ELEMENTS=${ELEMENTS:-10000000}
EXPERIMENTS=${EXPERIMENTS:-complex-matrix,speaker-listener-dial}
DEVICES=${DEVICES:-wgpu,flex}
WORK=${WORK:-65536}
WARMUP=${WARMUP:-3}
start=$SECONDS
step() { echo "::: $1 (t = $((SECONDS - start)) s)" | tee -a "$out/log.txt"; }

if [ -n "${KIT:-}" ]; then
  step "kit: $KIT"
  # Unpacked outside the kit, which stays as small as it was copied.
  kit_bin=$(mktemp -d)
  trap 'rm -rf "$kit_bin"' EXIT
  python3 -c 'import sys, tarfile
safe = {"filter": "data"} if hasattr(tarfile, "data_filter") else {}
with tarfile.open(sys.argv[1]) as t:
    t.extractall(sys.argv[2], **safe)' "$KIT/bin.tar.xz" "$kit_bin"
  BURN_COMM=$kit_bin/bin/burn-comm
  POP_STEP_BENCH=$kit_bin/bin/population_step
  if ! ldconfig -p | grep -q 'libvulkan\.so\.1'; then
    echo "no Vulkan loader here: installing the kit's ($(ls "$KIT"/deb))" | tee -a "$out/log.txt"
    for f in "$KIT"/deb/*.deb; do dpkg -x "$f" /; done
    ldconfig
  fi
  nvidia_icd=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
  if [ -z "${VK_DRIVER_FILES:-}" ] && [ -f "$nvidia_icd" ] &&
    ! ls /usr/share/vulkan/icd.d/nvidia* /etc/vulkan/icd.d/nvidia* >/dev/null 2>&1; then
    export VK_DRIVER_FILES=$nvidia_icd
  fi
fi

step "machine"
{
  date -u
  uname -srm
  echo "CPU cores: $(nproc)"
  grep -m1 'model name' /proc/cpuinfo || true
  if command -v nvidia-smi >/dev/null; then
    nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv
  else
    echo "nvidia-smi: not found"
  fi
  ls /usr/share/vulkan/icd.d /etc/vulkan/icd.d 2>/dev/null || echo "no Vulkan ICD files found"
  echo "VK_DRIVER_FILES=${VK_DRIVER_FILES:-}"
  ldconfig -p | grep 'libvulkan\.so\.1' || echo "no Vulkan loader (libvulkan.so.1) found"
} | tee "$out/machine.txt"

if [ -z "${BURN_COMM:-}" ]; then
  step "build (release, --features wgpu)"
  cargo build --release --features wgpu -p burn-comm-train --bin burn-comm 2>&1 | tail -3
  BURN_COMM=$CARGO_TARGET_DIR/release/burn-comm
fi

step "units on $ELEMENTS elements"
"$BURN_COMM" bench --devices "$DEVICES" --units "$ELEMENTS" --no-training | tee "$out/units.txt"

step "training"
: > "$out/training.txt"
IFS=, read -ra sizes <<< "$EPISODES"
for e in "${sizes[@]}"; do
  iterations=$(( WORK / e ))
  (( iterations < 3 )) && iterations=3
  step "E = $e: $iterations timed iterations after $WARMUP"
  "$BURN_COMM" bench --experiments "$EXPERIMENTS" --episodes "$e" --devices "$DEVICES" \
    --iterations "$iterations" --warmup "$WARMUP" | tee -a "$out/training.txt"
done
POPULATIONS=${POPULATIONS-1,5,25}
if [ -n "$POPULATIONS" ]; then
  step "population: the networks' step, one by one vs batched (E = ${POP_EPISODES:-256}; P = $POPULATIONS)"
  pop_args=(--devices "$DEVICES" --episodes "${POP_EPISODES:-256}" --population "$POPULATIONS")
  if [ -n "${POP_STEP_BENCH:-}" ]; then
    "$POP_STEP_BENCH" "${pop_args[@]}" | tee "$out/population.txt"
  else
    cargo bench -p burn-comm-train --features wgpu --bench population_step -- "${pop_args[@]}" \
      | tee "$out/population.txt"
  fi
fi
POP_TRAIN=${POP_TRAIN-1,25}
if [ -n "$POP_TRAIN" ]; then
  step "population training: whole iterations (E = ${POP_EPISODES:-256}; P = $POP_TRAIN)"
  "$BURN_COMM" bench --experiments speaker-listener-coma,speaker-listener-dial \
    --episodes "${POP_EPISODES:-256}" --devices "$DEVICES" --population "$POP_TRAIN" \
    --iterations 10 --warmup "$WARMUP" | tee "$out/population-training.txt"
fi
step "done; results in $out/"
