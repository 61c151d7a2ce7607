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
# The Python dependencies and Debian's Chromium (for the live view's browser test) install in
# the background while cargo lints, builds and tests: they are mostly downloads. Both are
# no-ops once installed. Their output is in .deps/setup-background.log.
mkdir -p .deps
(bash scripts/setup-python.sh --deps && bash scripts/setup-browser.sh) >.deps/setup-background.log 2>&1 &
BACKGROUND=$!
trap 'kill $BACKGROUND 2>/dev/null || true' EXIT
wait_background() {
  if ! wait "$BACKGROUND"; then
    cat .deps/setup-background.log >&2
    echo "test.sh: installing the Python dependencies or Chromium failed (above)" >&2
    return 1
  fi
}
stage "cargo fmt" cargo fmt --all -- --check
stage "import circles" python3 scripts/import-circles.py crates/racer-sim/src crates/racer-rl/src crates/racer/src
stage "cargo clippy" cargo clippy --workspace --all-targets --release -- -D warnings
stage "cargo test" cargo test --workspace --release
# The Python package: a venv in .deps/venv with the racer wheels built from this tree, then
# its tests (they use the racer program that `cargo test` built).
stage "wait for the background installs" wait_background
stage "setup-python" bash scripts/setup-python.sh
stage "pytest" .deps/venv/bin/pytest -q python/tests
