#!/usr/bin/env bash
# Builds the `csr:latest` Docker image from what this machine has (no registry needed):
# a rootfs with the csr binary, its shared libraries and the configs, under `FROM scratch`.
# Usage: deploy/build-image.sh [path/to/csr]   (default: target/release/csr, built if missing)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
binary="${1:-$root/target/release/csr}"
if [[ ! -x "$binary" ]]; then
  "$root/scripts/setup-mujoco.sh"
  (cd "$root" && cargo build --release --bin csr)
fi
context="$(mktemp -d)"
trap 'rm -rf "$context"' EXIT
rootfs="$context/rootfs"
mkdir -p "$rootfs/usr/local/bin" "$rootfs/usr/local/lib" "$rootfs/csr" "$rootfs/tmp" "$rootfs/runs"
cp "$binary" "$rootfs/usr/local/bin/csr"
cp "$root/.mujoco/lib/libmujoco.so.3.17.0" "$rootfs/usr/local/lib/"
# Every shared library the binary and MuJoCo load (MuJoCo itself is copied above), and the
# dynamic loader, at the paths the loader looks for them.
LD_LIBRARY_PATH="$root/.mujoco/lib" ldd "$binary" "$root/.mujoco/lib/libmujoco.so.3.17.0" \
  | awk '/libmujoco/ {next} /=> \// {print $3} /^[ \t]*\// {print $1}' | sort -u \
  | while read -r lib; do
      mkdir -p "$rootfs$(dirname "$lib")"
      cp -L "$lib" "$rootfs$lib"
    done
cp -r "$root/configs" "$rootfs/csr/configs"
cp "$root/deploy/Dockerfile" "$context/Dockerfile"
docker build --quiet --tag csr:latest "$context"
echo "built csr:latest"
