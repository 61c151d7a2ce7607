#!/usr/bin/env bash
# Installs libtorch 2.13.0 (the version tch 0.26 binds) into the git-ignored .deps/torch folder.
#
# Idempotent: a stamp file makes a second run a no-op. `.cargo/config.toml` points LIBTORCH at
# .deps/torch/torch, and racer-rl's build script sets an rpath to its libraries, so nobody sets
# LD_LIBRARY_PATH.
#
#   RACER_TORCH=cpu  (default) torch plus only the two small CUDA runtime libraries that
#                    libtorch_cpu.so links against (~540 MB); no GPU needed, no 3 GB CUDA wheels.
#   RACER_TORCH=cuda torch with all of its CUDA dependencies, for machines with an NVIDIA GPU.
#
# The wheels are downloaded once into .deps/wheels and kept: scripts/setup-python.sh and the
# fresh-install test (python/tests/test_install.py) install PyPI's torch from the same files,
# so nothing is fetched twice. Wheels already in a local folder (RACER_TORCH_WHEELS, default
# /tmp/torchwarm) are used when that folder exists; otherwise pip downloads them from PyPI.
set -euo pipefail
cd "$(dirname "$0")/.."

TORCH_VERSION=2.13.0
FLAVOUR="${RACER_TORCH:-cpu}"
DEST=.deps/torch
STAMP="$DEST/.installed-$TORCH_VERSION-$FLAVOUR"

if [[ -f "$STAMP" ]]; then
  exit 0
fi
# A cuda install also serves cpu users.
if [[ "$FLAVOUR" == cpu && -f "$DEST/.installed-$TORCH_VERSION-cuda" ]]; then
  exit 0
fi

case "$FLAVOUR" in
  cpu)
    PKGS=("torch==$TORCH_VERSION" "nvidia-cuda-runtime==13.0.96" "nvidia-cuda-cupti==13.0.85")
    DEPS=(--no-deps)
    ;;
  cuda)
    PKGS=("torch==$TORCH_VERSION")
    DEPS=()
    ;;
  *)
    echo "setup-libtorch: RACER_TORCH must be 'cpu' or 'cuda', not '$FLAVOUR'" >&2
    exit 2
    ;;
esac

PY=""
for cand in python3 python; do
  if command -v "$cand" >/dev/null 2>&1 && "$cand" -m pip --version >/dev/null 2>&1; then
    PY="$cand"
    break
  fi
done
if [[ -z "$PY" ]]; then
  echo "setup-libtorch: needs python3 with pip (e.g. apt-get install python3-pip)" >&2
  exit 1
fi

FIND_LINKS=()
WHEELS="${RACER_TORCH_WHEELS:-/tmp/torchwarm}"
if [[ -d "$WHEELS" ]]; then
  FIND_LINKS=(--find-links "$WHEELS")
fi

echo "setup-libtorch: installing torch $TORCH_VERSION ($FLAVOUR) into $DEST ..." >&2
PLATFORMS=()
for tag in manylinux2014_x86_64 manylinux_2_17_x86_64 manylinux_2_25_x86_64 manylinux_2_27_x86_64 manylinux_2_28_x86_64; do
  PLATFORMS+=(--platform "$tag")
done
TMP="$DEST.tmp.$$"
rm -rf "$TMP"
mkdir -p "$(dirname "$DEST")" .deps/wheels
# The wheel's libtorch is the same for every Python; pin the platform so any Python's pip
# fetches the same files.
"$PY" -m pip download --quiet --disable-pip-version-check --dest .deps/wheels \
  --only-binary=:all: "${PLATFORMS[@]}" --python-version 3.11 \
  "${DEPS[@]}" "${FIND_LINKS[@]}" "${PKGS[@]}"
"$PY" -m pip install --quiet --disable-pip-version-check --no-warn-script-location \
  --target "$TMP" --only-binary=:all: "${PLATFORMS[@]}" --python-version 3.11 \
  --no-index --find-links .deps/wheels "${DEPS[@]}" "${PKGS[@]}"
test -f "$TMP/torch/lib/libtorch_cpu.so"
rm -rf "$DEST"
mv "$TMP" "$DEST"
touch "$DEST/.installed-$TORCH_VERSION-$FLAVOUR"
echo "setup-libtorch: done" >&2
