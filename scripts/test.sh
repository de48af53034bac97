#!/usr/bin/env bash
# Runs the whole test suite on a fresh machine: installs what the tests need
# (the project-local Python environment with onnxruntime/onnx), then checks
# formatting, lints and runs every test.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/hhma-target}"
command -v cargo >/dev/null || { echo "error: cargo not found: install Rust (https://rustup.rs)" >&2; exit 1; }
if [ -f scripts/setup-python.sh ]; then bash scripts/setup-python.sh; fi
cargo fmt --all -- --check
cargo clippy --workspace --all-targets --locked -- -D warnings
cargo test --workspace --locked
