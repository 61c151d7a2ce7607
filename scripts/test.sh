#!/usr/bin/env bash
# The project's test command (README "Run the tests"; CI runs exactly this).
# Formatting and lints first: they fail in seconds, the tests take minutes. Each stage's
# time goes to stderr, so a slow CI run says where its time went.
set -euo pipefail
cd "$(dirname "$0")/.."
stage() {
  local name=$1 t0=$SECONDS
  shift
  "$@"
  echo "test.sh: $name took $((SECONDS - t0)) s" >&2
}
# libtorch for racer-rl (tch): installed once into .deps/, a no-op afterwards.
stage "setup-libtorch" bash scripts/setup-libtorch.sh
stage "cargo fmt" cargo fmt --all -- --check
stage "cargo clippy" cargo clippy --workspace --all-targets --release -- -D warnings
stage "cargo test" cargo test --workspace --release
# The Python package: a venv in .deps/venv with the racer wheels built from this tree, then
# its tests (they use the racer program that `cargo test` built).
stage "setup-python" bash scripts/setup-python.sh
stage "pytest" .deps/venv/bin/pytest -q python/tests
