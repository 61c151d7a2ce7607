#!/usr/bin/env bash
# The project's test command (README "Run the tests"; CI runs exactly this).
# Formatting and lints first: they fail in seconds, the tests take minutes.
set -euo pipefail
cd "$(dirname "$0")/.."
# libtorch for racer-rl (tch): installed once into .deps/, a no-op afterwards.
bash scripts/setup-libtorch.sh
cargo fmt --all -- --check
cargo clippy --workspace --all-targets --release -- -D warnings
cargo test --workspace --release
# The Python package: a venv in .deps/venv with the racer wheel built from this tree, then
# its tests (they use the racer program that `cargo test` built).
bash scripts/setup-python.sh
.deps/venv/bin/pytest -q python/tests
