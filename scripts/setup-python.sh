#!/usr/bin/env bash
# Sets up the Python side: a venv in the git-ignored .deps/venv with racer's two wheels, built
# by maturin into target/wheels (racer-deepracer: the simulator, crates/racer-py;
# racer-deepracer-train: racer.Trainer, racer.Policy and the racer command, crates/racer-py-train)
# and what the tests and examples use: gymnasium, Stable-Baselines3, Ray, pytest.
#
# torch is not downloaded a second time: the venv sees the wheel that setup-libtorch.sh
# unpacked into .deps/torch (a .pth file). That install holds only the libraries libtorch_cpu
# links against; `import torch` also loads libtorch_cuda's, so the rest of the wheel's
# declared CUDA libraries are added to it once (no GPU is needed to import them).
#
# Idempotent: the dependencies install once (a stamp file); the racer wheel is rebuilt and
# reinstalled every run, so the venv always holds the working tree's code.
#
#   --deps  only the venv and its dependencies, not the racer wheels: scripts/test.sh runs
#           this in the background while cargo builds and tests (it is mostly downloads).
set -euo pipefail
cd "$(dirname "$0")/.."
DEPS_ONLY=false
if [[ "${1:-}" == "--deps" ]]; then
  DEPS_ONLY=true
fi
bash scripts/setup-libtorch.sh

VENV=.deps/venv
TORCH_DIR="$PWD/.deps/torch"
REQS=python/requirements-dev.txt
STAMP="$VENV/.installed-$(sha256sum "$REQS" scripts/setup-python.sh | sha256sum | cut -c1-16)"

if [[ ! -f "$TORCH_DIR/.python-importable" ]]; then
  echo "setup-python: adding torch's CUDA libraries to $TORCH_DIR so that \`import torch\` works ..." >&2
  TMP="$TORCH_DIR.cuda.$$"
  rm -rf "$TMP"
  # The wheel's Requires-Dist for Linux (torch 2.13.0), minus the two setup-libtorch has;
  # downloaded into .deps/wheels, where the fresh-install test finds them too.
  CUDA_LIBS=(nvidia-cublas==13.1.1.3 nvidia-cuda-nvrtc==13.0.88 nvidia-cudnn-cu13==9.20.0.48
    nvidia-cufft==12.0.0.61 nvidia-cufile==1.15.1.6 nvidia-curand==10.4.0.35
    nvidia-cusolver==12.0.4.66 nvidia-cusparse==12.6.3.3 nvidia-cusparselt-cu13==0.8.1
    nvidia-nccl-cu13==2.29.7 nvidia-nvjitlink==13.5.79 nvidia-nvshmem-cu13==3.4.5
    nvidia-nvtx==13.0.85)
  python3 -m pip download --quiet --disable-pip-version-check --dest .deps/wheels \
    --only-binary=:all: --no-deps "${CUDA_LIBS[@]}"
  python3 -m pip install --quiet --disable-pip-version-check --no-warn-script-location \
    --target "$TMP" --only-binary=:all: --no-deps --no-index --find-links .deps/wheels "${CUDA_LIBS[@]}"
  cp -a "$TMP/nvidia/." "$TORCH_DIR/nvidia/"
  cp -a "$TMP"/*.dist-info "$TORCH_DIR/"
  rm -rf "$TMP"
  touch "$TORCH_DIR/.python-importable"
fi

if [[ ! -f "$STAMP" ]]; then
  echo "setup-python: creating $VENV ..." >&2
  rm -rf "$VENV"
  python3 -m venv "$VENV"
  SITE=$("$VENV/bin/python" -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")
  echo "$TORCH_DIR" > "$SITE/racer-torch.pth"
  "$VENV/bin/pip" install --quiet --disable-pip-version-check -r "$REQS"
  # SB3 declares torch, which pip would fetch again with all of CUDA: its other
  # requirements are in requirements-dev.txt, so install it alone.
  "$VENV/bin/pip" install --quiet --disable-pip-version-check --no-deps stable-baselines3==2.9.2
  "$VENV/bin/python" -c "import torch, stable_baselines3, gymnasium" >&2
  touch "$STAMP"
fi

if $DEPS_ONLY; then
  echo "setup-python: dependencies done ($VENV)" >&2
  exit 0
fi

echo "setup-python: building the racer wheels ..." >&2
rm -rf target/wheels
(cd python && "../$VENV/bin/maturin" build --quiet --release -o ../target/wheels) >&2
(cd python/train && "../../$VENV/bin/maturin" build --quiet --release -o ../../target/wheels) >&2
# --no-deps: torch is .deps/torch (the .pth above), not a second download from PyPI.
"$VENV/bin/pip" install --quiet --disable-pip-version-check --force-reinstall --no-deps \
  target/wheels/racer_deepracer-*.whl target/wheels/racer_deepracer_train-*.whl
echo "setup-python: done ($VENV)" >&2
