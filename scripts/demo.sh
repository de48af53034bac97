#!/usr/bin/env bash
# The main job on the shipped defaults: build (the dev profile, whose dependencies
# are optimised; tests share the build), then run a search mission and the
# comparison against the paper's Table II.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/hhma-target}"
command -v cargo >/dev/null || { echo "error: cargo not found: install Rust (https://rustup.rs)" >&2; exit 1; }
if [ -f scripts/setup-python.sh ]; then bash scripts/setup-python.sh; fi
cargo build --locked --bins
hhma="$CARGO_TARGET_DIR/debug/hhma"
# The trained policies (models/) on one seed they solve in 59 s, then a baseline.
"$hhma" episode --config configs/paper.toml --planner rl --seed 108 --out out/demo
"$hhma" episode --config configs/paper.toml --planner dense-parallel --motion ideal --out out/demo-dense-parallel
# The rehearsal: the sim and five vehicle processes over Zenoh on loopback, in lockstep.
"$hhma" run --config configs/paper.toml --planner oracle --out out/demo-zenoh
"$hhma" eval --config configs/paper.toml --planner all --episodes 200 --out out/demo-eval
echo "pictures: out/demo/trajectory.png, out/demo-dense-parallel/trajectory.png, out/demo-zenoh/trajectory.png; tables: out/demo-eval/"
