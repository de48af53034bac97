#!/usr/bin/env bash
# The generalisation table: rl, homing, bayes, oracle and the best sweep (the
# dense extended square: the highest success of the paper's four on its
# scenario, kinematic) on scenarios
# beyond the paper's one (two formations, other sonar ranges, a drifting
# target, degraded links), N episodes per cell, kinematic motion.
#
#   bash scripts/generalisation.sh [HHMA_BINARY] [N] [N_SWEEP] [OUT_DIR] [OURS_FLAGS]
#
# OURS_FLAGS (one string, e.g. "--set mission.home_on_contact=true") is added
# to every cell for rl, homing and bayes only: the oracle and the sweep stay
# the reference they are in the default table.
# rl, homing, bayes and oracle run N episodes per cell (default 1000) with a 1000 s
# limit; the sweep, whose episodes are 20-100x longer, N_SWEEP (default 200)
# with the scenario's limit. Prints a Markdown table (and writes
# OUT_DIR/generalisation.md and .json): per cell each planner's success rate
# and mean search time, rl's and bayes's times over the oracle's, and whether
# each meets the target (success >= 99 %, or the oracle's own rate if lower,
# and mean time <= 1.5x the oracle's). bayes has its own per-cell time target
# (the cell's second field: 1.25x on the paper's scenario, 1.6x with the 40 m
# sonar, where the oracle's straight line costs nothing; "-" for the TDMA
# modem cells, whose target is success >= 95 % alone).
set -euo pipefail
cd "$(dirname "$0")/.."
hhma="${1:-${CARGO_TARGET_DIR:-$HOME/.cache/hhma-target}/debug/hhma}"
episodes="${2:-1000}"
sweep_episodes="${3:-200}"
out="${4:-out/generalisation}"
ours_text="${5:-}"
read -r -a ours <<< "$ours_text"
[ -x "$hhma" ] || { echo "error: no hhma binary at '$hhma' (build it, or pass its path)" >&2; exit 1; }
mkdir -p "$out"
# name|bayes time target|flags
cells=(
    "paper.toml|1.25|--config configs/paper.toml"
    "two-formations.toml|1.5|--config configs/two-formations.toml"
    "sonar 40 m|1.6|--set sonar.range=40"
    "sonar 80 m|1.5|--set sonar.range=80"
    "drift 0.25 m/s|1.5|--set target.drift_speed=0.25"
    "drift 0.5 m/s|1.5|--set target.drift_speed=0.5"
    "drift 1 m/s|1.5|--set target.drift_speed=1"
    "links lossy|1.5|--links lossy"
    "links harsh|1.5|--links harsh"
    "WHOI Micro-Modem, TDMA|-|--links whoi-micromodem --set links.acoustic.mac=tdma"
    "Nanomodem, TDMA|-|--links nanomodem --set links.acoustic.mac=tdma"
    "EvoLogics S2C, TDMA|-|--links evologics-s2c --set links.acoustic.mac=tdma"
)
for cell in "${cells[@]}"; do
    name="${cell%%|*}"
    read -r -a flags <<< "${cell#*|*|}"
    dir="$out/$(echo "$name" | tr 'A-Z' 'a-z' | tr -c 'a-z0-9.\n' '-')"
    echo "generalisation: $name ($episodes episodes of rl, homing, bayes, oracle; $sweep_episodes of the sweep)" >&2
    "$hhma" eval "${flags[@]}" "${ours[@]}" --planner rl,homing,bayes --episodes "$episodes" --max-time 1000 \
        --motion kinematic --json --out "$dir" | tail -n 1 > "$dir.json"
    "$hhma" eval "${flags[@]}" --planner oracle --episodes "$episodes" --max-time 1000 \
        --motion kinematic --json --out "$dir-oracle" | tail -n 1 > "$dir-oracle.json"
    "$hhma" eval "${flags[@]}" --planner dense-extended-square --episodes "$sweep_episodes" \
        --motion kinematic --json --out "$dir-sweep" | tail -n 1 > "$dir-sweep.json"
done
OURS="$ours_text" python3 - "$out" "${cells[@]}" <<'EOF'
import json, os, sys
out, cells = sys.argv[1], sys.argv[2:]
rows, doc = [], []
def slug(name):
    return "".join(c if c in "abcdefghijklmnopqrstuvwxyz0123456789." else "-" for c in name.lower())
for cell in cells:
    name, bayes_target, flags = cell.split("|", 2)
    stats = {p["planner"]: p
             for part in ("", "-oracle", "-sweep")
             for p in json.load(open(f"{out}/{slug(name)}{part}.json"))["planners"]}
    best = stats["dense-extended-square"]
    oracle = stats["oracle"]
    need = min(0.99, oracle["success_rate"])
    ratio, met = {}, {}
    for p in ("rl", "bayes"):
        ratio[p] = (stats[p]["mean_success_time_s"] or float("inf")) / oracle["mean_success_time_s"]
        met[p] = stats[p]["success_rate"] >= need and ratio[p] <= 1.5
    if bayes_target == "-":
        met["bayes"] = stats["bayes"]["success_rate"] >= 0.95
        goal = "success ≥ 95 %"
    else:
        goal = f"≤ {bayes_target}"
        met["bayes"] = stats["bayes"]["success_rate"] >= need and ratio["bayes"] <= float(bayes_target)
    fig = lambda s: (f'{100 * s["success_rate"]:.1f} % / {s["mean_success_time_s"]:.1f} s'
                     if s["mean_success_time_s"] is not None else f'{100 * s["success_rate"]:.1f} % / —')
    yes = lambda p: "yes" if met[p] else "no"
    rows.append(f'| {name} | {fig(stats["rl"])} | {fig(stats["homing"])} | {fig(stats["bayes"])} | '
                f'{fig(oracle)} | {fig(best)} | {ratio["rl"]:.2f} | {yes("rl")} | '
                f'{ratio["bayes"]:.2f} ({goal}) | {yes("bayes")} |')
    doc.append({"cell": name, "flags": flags, "rl_homing_flags": os.environ["OURS"],
                "planners": list(stats.values()),
                "rl_time_over_oracle": ratio["rl"], "target_met": met["rl"],
                "bayes_time_over_oracle": ratio["bayes"], "bayes_target": goal,
                "bayes_target_met": met["bayes"]})
table = "\n".join([
    "| cell | rl | homing | bayes | oracle | dense extended square | rl time / oracle | rl target met | bayes time / oracle (target) | bayes target met |",
    "|---|---:|---:|---:|---:|---:|---:|---|---:|---|",
    *rows,
])
print(table)
open(f"{out}/generalisation.md", "w").write(table + "\n")
json.dump(doc, open(f"{out}/generalisation.json", "w"), indent=1)
EOF
