#!/usr/bin/env bash
# Measures what docs/results.md and docs/performance.md show, then writes
# those pages (and README.md's headline results) from the measured outputs.
#
#   bash scripts/results.sh [--quick] [--render] [STEP...]
#
# STEPs (default: all of them, in this order):
#   table2          Table II under the paper's protocol (hhma eval --protocol paper)
#   generalisation  scripts/generalisation.sh: rl, homing, bayes, oracle, the best sweep
#   acoustic        the two acoustic maps (hhma sweep: bit rate x MAC, source level x fading)
#   bench           hhma bench: lockstep over Zenoh, in process, Zenoh's own floor, jitter
#   criterion       cargo bench: the Bayesian planner, the link emulator, the world step
#
# A full run stores each step's outputs in docs/data/STEP/ with a
# provenance.json (command, commit, date, nproc, load at its start and end)
# and renders the pages from docs/data/. --quick runs short versions of every step (fewer episodes,
# shorter benches) into out/results-quick/ and renders the pages from there:
# a check that the whole chain works, not figures to commit (`git checkout
# docs README.md` or `--render` puts the stored ones back). --render measures
# nothing and renders the pages from docs/data/ again.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/hhma-target}"

quick=0
render_only=0
steps=()
for arg in "$@"; do
    case "$arg" in
        --quick) quick=1 ;;
        --render) render_only=1 ;;
        table2 | generalisation | acoustic | bench | criterion) steps+=("$arg") ;;
        *) echo "error: results.sh: unknown argument '$arg' (expected --quick, --render or a step: table2 generalisation acoustic bench criterion)" >&2; exit 2 ;;
    esac
done
[ ${#steps[@]} -gt 0 ] || steps=(table2 generalisation acoustic bench criterion)

data=docs/data
[ "$quick" = 1 ] && data=out/results-quick
work="out/results-work"

render() {
    python3 scripts/render_results.py "$data" $([ "$quick" = 1 ] && echo --quick)
}
if [ "$render_only" = 1 ]; then
    render
    exit 0
fi

command -v cargo >/dev/null || { echo "error: cargo not found: install Rust (https://rustup.rs)" >&2; exit 1; }
if [ -f scripts/setup-python.sh ]; then bash scripts/setup-python.sh; fi
cargo build --locked --bins --quiet
hhma="$CARGO_TARGET_DIR/debug/hhma"

# provenance DIR COMMAND...: what made DIR's outputs, on which commit and machine.
provenance() {
    local dir="$1"
    shift
    python3 - "$dir" "$quick" "$load_before" "$*" <<'EOF'
import json, os, subprocess, sys, time
dir, quick, load, command = sys.argv[1:]
commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True).stdout.strip()
json.dump({
    "command": command,
    "commit": commit + ("+changes" if dirty else ""),
    "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    "machine": f"{os.cpu_count()} cores, load {load} at the start, {open('/proc/loadavg').read().split()[0]} at the end",
    "quick": quick == "1",
}, open(os.path.join(dir, "provenance.json"), "w"), indent=1)
EOF
}

# step NAME: a fresh output directory for it, and the load before it starts.
step() {
    echo "results: $1 ($([ "$quick" = 1 ] && echo quick || echo full))" >&2
    rm -rf "${data:?}/$1" "${work:?}/$1"
    mkdir -p "$data/$1" "$work/$1"
    load_before="$(cut -d' ' -f1 /proc/loadavg)"
}

run_table2() {
    local n=1000
    [ "$quick" = 1 ] && n=100
    step table2
    local cmd=(eval --protocol paper --planner all --episodes "$n" --out "$work/table2")
    "$hhma" "${cmd[@]}" > "$data/table2/table.md"
    cp "$work/table2/eval.json" "$data/table2/"
    provenance "$data/table2" hhma eval --protocol paper --planner all --episodes "$n"
}

run_generalisation() {
    local n=1000 n_sweep=200
    [ "$quick" = 1 ] && n=100 n_sweep=20
    step generalisation
    bash scripts/generalisation.sh "$hhma" "$n" "$n_sweep" "$work/generalisation" > /dev/null
    cp "$work/generalisation/generalisation.json" "$work/generalisation/generalisation.md" "$data/generalisation/"
    provenance "$data/generalisation" bash scripts/generalisation.sh HHMA "$n" "$n_sweep"
}

run_acoustic() {
    local n=200
    [ "$quick" = 1 ] && n=20
    step acoustic
    local maps=(
        "bitrate-mac|--links nanomodem --set links.acoustic.backoff=2 --param links.acoustic.bitrate --values 80,640,2400,13900 --param links.acoustic.mac --values none,aloha,tdma"
        "sl-fading|--links physical --set links.acoustic.rician_k=3 --param links.acoustic.physical.source_level --values 115,120,125,130,140 --param links.acoustic.fading --values none,rician,rayleigh"
    )
    for map in "${maps[@]}"; do
        local name="${map%%|*}" flags
        read -r -a flags <<< "${map#*|}"
        mkdir -p "$data/acoustic/$name"
        "$hhma" sweep "${flags[@]}" --planner rl,homing,oracle --episodes "$n" --max-time 600 \
            --out "$work/acoustic/$name" > /dev/null
        cp "$work/acoustic/$name"/sweep.csv "$work/acoustic/$name"/sweep-*.png "$data/acoustic/$name/"
        provenance "$data/acoustic/$name" hhma sweep "${flags[@]}" --planner rl,homing,oracle --episodes "$n" --max-time 600
        load_before="$(cut -d' ' -f1 /proc/loadavg)"
    done
}

run_bench() {
    local episodes=3 max_time=1000 realtime=3 floor=2000
    [ "$quick" = 1 ] && episodes=1 max_time=200 realtime=1 floor=300
    step bench
    local cmd=(bench --configs configs/paper.toml,configs/two-formations.toml,configs/bench/four-formations.toml,configs/bench/eight-formations.toml
        --episodes "$episodes" --max-time "$max_time" --realtime-episodes "$realtime" --floor-ticks "$floor")
    "$hhma" "${cmd[@]}" --out "$work/bench" 2> "$work/bench/stderr.log" | grep -v '^wrote ' > "$data/bench/bench.md"
    cp "$work/bench/scaling.png" "$data/bench/"
    provenance "$data/bench" hhma "${cmd[@]}"
}

run_criterion() {
    local args=()
    [ "$quick" = 1 ] && args=(--warm-up-time 1 --measurement-time 2)
    step criterion
    local cmd=(cargo bench --locked -p hhma-agents --bench planner -p hhma-links --bench emulator -p hhma-sim --bench world_step)
    [ ${#args[@]} -gt 0 ] && cmd+=(-- "${args[@]}")
    "${cmd[@]}" > "$work/criterion/cargo-bench.log" 2>&1 || { tail -20 "$work/criterion/cargo-bench.log" >&2; exit 1; }
    python3 scripts/render_results.py --collect-criterion "$CARGO_TARGET_DIR/criterion" "$data/criterion/criterion.json"
    provenance "$data/criterion" "${cmd[@]}"
}

for s in "${steps[@]}"; do
    "run_$s"
done
render
