#!/usr/bin/env bash
# Fetch MuJoCo 3.17.0 from the official PyPI wheel and unpack the shared library and headers
# into `.mujoco/` at the repository root (git-ignored). Idempotent: does nothing when the
# library is already there. `.cargo/config.toml` points mujoco-rs at `.mujoco/lib`, and the
# linker flags there give every binary an rpath to it, so nobody exports variables by hand.
set -euo pipefail

VERSION=3.17.0
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
dest="$root/.mujoco"
lib="$dest/lib/libmujoco.so.$VERSION"

if [[ -f "$lib" && -f "$dest/include/mujoco/mujoco.h" && -L "$dest/lib/libmujoco.so" ]]; then
  echo "MuJoCo $VERSION already set up in $dest"
  exit 0
fi

pip=""
for candidate in pip3 pip "python3 -m pip"; do
  if $candidate --version >/dev/null 2>&1; then pip="$candidate"; break; fi
done
if [[ -z "$pip" ]]; then
  echo "error: setup-mujoco needs pip (python3 -m pip) to download the mujoco==$VERSION wheel from PyPI" >&2
  exit 1
fi

tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
echo "Downloading the mujoco==$VERSION wheel from PyPI..."
if ! $pip download --quiet --no-deps --dest "$tmp" "mujoco==$VERSION"; then
  echo "error: 'pip download mujoco==$VERSION' failed; check the network access to PyPI and retry" >&2
  exit 1
fi
wheel="$(ls "$tmp"/mujoco-"$VERSION"-*.whl 2>/dev/null | head -n 1)"
if [[ -z "$wheel" ]]; then
  echo "error: pip did not produce a mujoco-$VERSION wheel in $tmp" >&2
  exit 1
fi

python3 - "$wheel" "$tmp/unpacked" <<'PY'
import sys, zipfile
wheel, out = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(wheel) as z:
    names = [n for n in z.namelist() if n.startswith("mujoco/libmujoco.so") or n.startswith("mujoco/include/mujoco/")]
    if not any(n.startswith("mujoco/libmujoco.so.") for n in names):
        sys.exit(f"error: {wheel} holds no mujoco/libmujoco.so.*")
    for n in names:
        z.extract(n, out)
PY

rm -rf "$dest.partial"
mkdir -p "$dest.partial/lib" "$dest.partial/include"
cp "$tmp/unpacked/mujoco/libmujoco.so.$VERSION" "$dest.partial/lib/"
cp -r "$tmp/unpacked/mujoco/include/mujoco" "$dest.partial/include/"
ln -s "libmujoco.so.$VERSION" "$dest.partial/lib/libmujoco.so"
rm -rf "$dest"
mv "$dest.partial" "$dest"
echo "MuJoCo $VERSION is in $dest"
