#!/usr/bin/env bash
# The main job on the shipped defaults: build, then a search mission rehearsed
# over Zenoh with the trained policies, and the comparison against the paper's
# Table II.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/hhma-target}"
command -v cargo >/dev/null || { echo "error: cargo not found: install Rust (https://rustup.rs)" >&2; exit 1; }
if [ -f scripts/setup-python.sh ]; then bash scripts/setup-python.sh; fi
# The binaries the demo runs, in the dev profile (dependencies optimised) and
# without tract (ONNX Runtime runs the policies): the shortest cold build.
cargo build --locked --bins --quiet
hhma="$CARGO_TARGET_DIR/debug/hhma"
# The rehearsal: the sim and five vehicle processes (UAV, USV, three UUVs) over
# Zenoh on loopback, in lockstep, the USV and UUVs running the shipped policies.
"$hhma" run --config configs/paper.toml --planner rl --seed 1 --out out/demo
# Table II under the paper's protocol: the shipped policies, our homing rules, the paper's four sweeps and
# the oracle on 200 seeded episodes each, beside the paper's published figures.
"$hhma" eval --config configs/paper.toml --protocol paper --planner all --episodes 200 --out out/demo-eval
echo "picture: out/demo/trajectory.png; tables: out/demo-eval/eval.csv, out/demo-eval/eval.json"
# The build stays in the target directory; say how to call it as `hhma`.
echo "hhma is $hhma; to run it as \`hhma\` (as docs/ does): export PATH=\"$CARGO_TARGET_DIR/debug:\$PATH\""
