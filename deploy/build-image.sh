#!/usr/bin/env bash
# Builds the `csr:latest` Docker image from what this machine has (no registry needed):
# a rootfs with the csr binary, its shared libraries and the configs, under `FROM scratch`.
# Usage: deploy/build-image.sh [path/to/csr]   (default: target/release/csr, built if missing)
# Environment: CSR_IMAGE (the tag, default csr:latest), CSR_BASE (the base image, default scratch).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
binary="${1:-$root/target/release/csr}"
if [[ ! -x "$binary" && -z "${1:-}" ]]; then
  "$root/scripts/setup-mujoco.sh"
  (cd "$root" && cargo build --release --bin csr)
fi
if [[ ! -x "$binary" ]]; then
  echo "build-image.sh: $binary is not an executable csr binary" >&2
  exit 2
fi
binary="$(cd "$(dirname "$binary")" && pwd)/$(basename "$binary")"
tag="${CSR_IMAGE:-csr:latest}"
context="$(mktemp -d)"
trap 'rm -rf "$context"' EXIT
rootfs="$context/rootfs"
mkdir -p "$rootfs/usr/local/bin" "$rootfs/usr/local/lib" "$rootfs/csr" "$rootfs/tmp" "$rootfs/runs"
cp "$binary" "$rootfs/usr/local/bin/csr"
cp "$root/.mujoco/lib/libmujoco.so.3.17.0" "$rootfs/usr/local/lib/"
# Every shared library the binary and MuJoCo load (MuJoCo itself is copied above), and the
# dynamic loader, at the paths the loader looks for them.
# One file per ldd call: given several, ldd prints a `path:` header line before each.
for file in "$binary" "$root/.mujoco/lib/libmujoco.so.3.17.0"; do
  LD_LIBRARY_PATH="$root/.mujoco/lib" ldd "$file"
done | awk '/libmujoco/ {next} /=> \// {print $3} /^[ \t]*\// {print $1}' | sort -u \
  | while read -r lib; do
      mkdir -p "$rootfs$(dirname "$lib")"
      cp -L "$lib" "$rootfs$lib"
    done
cp -r "$root/configs" "$rootfs/csr/configs"
cp "$root/deploy/Dockerfile" "$context/Dockerfile"
# BASE: the image to build on; `scratch` needs no registry, e.g. `debian:bookworm-slim`
# where one is reachable (`CSR_BASE=debian:bookworm-slim deploy/build-image.sh`).
docker build --quiet --build-arg "BASE=${CSR_BASE:-scratch}" --tag "$tag" "$context"
echo "built $tag"
