#!/usr/bin/env bash
# Prepares, on a machine with Rust, what scripts/gpu-bench.sh needs on a GPU node that has
# neither a Rust toolchain nor a network (as many clusters' GPU partitions): no `cargo build`
# there.
#
#   scripts/gpu-kit.sh [KIT_DIR]          # default KIT_DIR: gpu-kit (ignored by git)
#
# 1. builds the CLI (release, --features wgpu) and the population_step bench (the bench
#    profile, --features wgpu), strips both and packs them as KIT_DIR/bin.tar.xz;
# 2. downloads the Vulkan loader (Debian's libvulkan1) as KIT_DIR/deb/*.deb, for a machine
#    whose image has the GPU's Vulkan driver but not the loader (`apt-get download`, network
#    here);
# 3. prints the command to run there, with KIT_DIR copied beside the working tree:
#
#      KIT=gpu-kit scripts/gpu-bench.sh "$OUT"
#
#    With KIT set, gpu-bench.sh unpacks the binaries, installs the loader when `ldconfig -p`
#    shows none (dpkg -x into /: root only), points Vulkan at the NVIDIA driver's ICD file
#    when the image keeps it under /usr/local/nvidia, and runs every step from the kit
#    (no cargo).
#
# A cold build of the wgpu release takes tens of minutes on 2 cores; rebuilding after a change
# of the workspace only, a few. The script prints the packed kit's size (about 17 MB).
set -euo pipefail
cd "$(dirname "$0")/.."
kit=${1:-gpu-kit}
mkdir -p "$kit/deb" "$kit/bin"
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$PWD/target}

echo "::: build: burn-comm (release, --features wgpu)"
cargo build --release --features wgpu -p burn-comm-train --bin burn-comm
cp "$CARGO_TARGET_DIR/release/burn-comm" "$kit/bin/burn-comm"

echo "::: build: the population_step bench (bench profile, --features wgpu)"
bench=$(cargo bench --no-run --features wgpu -p burn-comm-train --bench population_step \
  --message-format=json 2>/dev/null |
  python3 -c 'import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["name"] == "population_step":
        print(m["executable"])')
[ -n "$bench" ] || { echo "gpu-kit: the population_step bench did not build" >&2; exit 1; }
cp "$bench" "$kit/bin/population_step"

strip "$kit/bin/burn-comm" "$kit/bin/population_step"
# xz halves what gzip leaves (≈ 17 MB against 33 MB for the two), for a smaller copy to the
# node; Python's tarfile packs and unpacks it, so the GPU node needs no xz binary.
rm -f "$kit/bin.tar.xz"
python3 -c 'import sys, tarfile
with tarfile.open(sys.argv[1], "w:xz", preset=9) as t:
    t.add(sys.argv[2], arcname="bin")' "$kit/bin.tar.xz" "$kit/bin"
rm -r "$kit/bin"

echo "::: the Vulkan loader (libvulkan1)"
lists=$(mktemp -d)
mkdir -p "$lists/partial"
apt_opts=(-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 "-oDir::State::Lists=$lists")
apt-get "${apt_opts[@]}" update >/dev/null 2>&1 || true  # a failure shows in the download below
rm -f "$kit"/deb/*.deb  # one version only: gpu-bench.sh unpacks every .deb it finds
(cd "$kit/deb" && apt-get "${apt_opts[@]}" download libvulkan1 2>&1 | grep -v '^W: Download is performed unsandboxed' || true)
rm -rf "$lists"
ls "$kit"/deb/*.deb >/dev/null

echo "::: kit: $(du -sh "$kit" | cut -f1) in $kit (the working tree: $(du -sh --exclude=.git --exclude="$kit" --exclude=target . | cut -f1))"
echo "On the GPU node, with $kit copied beside the checkout:  KIT=$kit scripts/gpu-bench.sh OUT_DIR"
