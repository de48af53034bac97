#!/usr/bin/env bash
# Runs the whole test suite on a fresh machine: installs what the tests need
# (the project-local Python environment with onnxruntime/onnx), then checks
# formatting, lints and runs every test, and installs and checks the Python
# package.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/hhma-target}"
command -v cargo >/dev/null || { echo "error: cargo not found: install Rust (https://rustup.rs)" >&2; exit 1; }
if [ -f scripts/setup-python.sh ]; then bash scripts/setup-python.sh; fi
cargo fmt --all -- --check
# Both builds: the default one (ONNX Runtime only) and the one with tract,
# the pure-Rust fallback engine, which the tests check against ONNX Runtime.
cargo clippy --workspace --all-targets --locked -- -D warnings
cargo clippy --workspace --all-targets --locked --features hhma-agents/tract -- -D warnings
cargo test --workspace --locked --features hhma-agents/tract
# The Python package as README.md installs it (maturin, this target dir), then
# checked from the install rather than from the source tree.
.venv/bin/pip install --quiet --force-reinstall --no-deps ./python
.venv/bin/python python/tests/installed.py
