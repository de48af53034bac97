#!/usr/bin/env bash
# Prints the episode digest of every planner on seeds SEED..SEED+N-1, in
# process and over Zenoh (lockstep), one line each: planner, transport, seed,
# digest. Run it with the build before a refactor and after it and diff the two
# outputs: a change that must not alter behaviour leaves them identical.
#
#   bash scripts/digests.sh [HHMA_BINARY] [N] [SEED] > digests.txt
set -euo pipefail
cd "$(dirname "$0")/.."
hhma="${1:-${CARGO_TARGET_DIR:-$HOME/.cache/hhma-target}/debug/hhma}"
episodes="${2:-20}"
seed="${3:-1}"
[ -x "$hhma" ] || { echo "error: no hhma binary at '$hhma' (build it, or pass its path)" >&2; exit 1; }
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for planner in rl homing bayes parallel dense-parallel extended-square dense-extended-square oracle; do
    for transport in in-process zenoh; do
        flag=()
        [ "$transport" = in-process ] && flag=(--in-process)
        echo "digests: $planner $transport ($episodes episodes)" >&2
        "$hhma" run --config configs/paper.toml --planner "$planner" --seed "$seed" \
            --episodes "$episodes" "${flag[@]}" --json --out "$out/$planner-$transport" 2>/dev/null |
            tail -n 1 |
            python3 -c '
import json, sys
planner, transport = sys.argv[1], sys.argv[2]
run = json.loads(sys.stdin.read())
for e in run["episodes"]:
    r = e["result"]
    print(planner, transport, r["seed"], r["digest"])
' "$planner" "$transport"
    done
done
