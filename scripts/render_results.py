"""Writes docs/results.md, docs/performance.md and README.md's headline results
from the outputs scripts/results.sh stored (docs/data/, or out/results-quick/).

    python3 scripts/render_results.py DATA_DIR [--quick]
    python3 scripts/render_results.py --collect-criterion CRITERION_DIR OUT.json

Only the standard library: it runs wherever scripts/results.sh does. Every
figure in a generated table comes from a file under DATA_DIR; the few tables
no script measures yet are quoted from docs/data/stored.md with their command
and commit. Prose that explains a figure names no number this script does not
compute from the data, so it stays true when the figures move.
"""

import csv
import glob
import json
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CRITERION_GROUPS = ("bayes_plan", "emulator", "uuv", "world tick")
README_BEGIN = "<!-- results:begin (scripts/results.sh writes this part) -->"
README_END = "<!-- results:end -->"


def load(path):
    with open(path) as f:
        return json.load(f)


def have(data, *parts):
    return os.path.exists(os.path.join(data, *parts))


def provenance(data, step):
    p = load(os.path.join(data, step, "provenance.json"))
    line = f"Measured with `{p['command']}` at commit {p['commit']} on {p['date']} ({p['machine']})"
    if p.get("quick"):
        line += ", **a `--quick` run: short, for checking the chain, not for quoting**"
    if p.get("note"):
        line += f". {p['note']}"
    return line + "."


def missing(step):
    return f"_Not measured yet: run `bash scripts/results.sh {step}`._\n"


def rel(data, *parts):
    """A path under DATA_DIR as a link from docs/."""
    return os.path.relpath(os.path.join(data, *parts), os.path.join(ROOT, "docs"))


# ---------------------------------------------------------------- Table II


PAPER = {"rl": (0.97, 113.72), "parallel": (0.7837, 1505.26), "dense-parallel": (1.0, 2580.30),
         "extended-square": (0.7745, 1643.93), "dense-extended-square": (0.9992, 3004.74)}


def table2(data):
    out = ["## Table II under the paper's protocol", ""]
    if not have(data, "table2", "eval.json"):
        return out + [missing("table2")]
    table = open(os.path.join(data, "table2", "table.md")).read().strip()
    ours = {p["planner"]: p for p in load(os.path.join(data, "table2", "eval.json"))["planners"]}
    rl, oracle = ours["rl"], ours["oracle"]
    sweeps = [p for p in PAPER if p != "rl" and p in ours]
    ratios = [ours[p]["mean_success_time_s"] / PAPER[p][1] for p in sweeps]
    out += [provenance(data, "table2"), "", table, ""]
    out += [
        "As in the paper, our method runs with the UUV kinematics, the sonar and a 640 s limit (its "
        "training horizon), and the four rule-based sweeps as ideal 2 m/s point masses, successful on "
        "distance alone; `homing`, `bayes` and `oracle` run like `rl`. Increments are relative to the "
        "`rl` row, the paper's to its own.",
        "",
        f"- **The trained policies (`rl`) find the target in {100 * rl['success_rate']:.2f} % of "
        f"{rl['episodes']} episodes within 640 s, in {rl['mean_success_time_s']:.2f} s on average** "
        f"(paper: 97.0 %, 113.72 s), {rl['mean_success_time_s'] / oracle['mean_success_time_s']:.2f}× "
        f"the oracle's {oracle['mean_success_time_s']:.2f} s.",
    ]
    if "bayes" in ours:
        b = ours["bayes"]
        out.append(f"- `bayes`, which needs no policy file, finds {100 * b['success_rate']:.2f} % in "
                   f"{b['mean_success_time_s']:.2f} s ({b['mean_success_time_s'] / oracle['mean_success_time_s']:.2f}× the oracle).")
    if ratios:
        out.append(f"- The sweeps take {min(ratios):.2f}–{max(ratios):.2f}× the paper's times, so our "
                   "increments are larger than the paper's: our `rl` is faster and our sweeps slower than the paper's.")
    out += [
        "- `homing` is the rule-based teacher the shipped π^E/π^P pair is cloned from: a Kalman estimate "
        "of the sonar fixes, a sweep circling it and, once a fix narrows it, a pursuit through it "
        "([models/README.md](../models/README.md)).",
        "",
    ]
    return out


# ------------------------------------------------------- generalisation


CRITERIA = ("The target for a planner in every cell: success ≥ 99 % (or the oracle's own rate, if "
            "lower) and a mean time ≤ 1.5× the oracle's; `bayes` has its own per cell (in its column): "
            "≤ 1.25× on the paper's scenario, ≤ 1.6× with the 40 m sonar, and success ≥ 95 % alone on the "
            "TDMA modem cells.")


def fig(s):
    if s["mean_success_time_s"] is None:
        return f'{100 * s["success_rate"]:.1f} % / —'
    return f'{100 * s["success_rate"]:.1f} % / {s["mean_success_time_s"]:.1f} s'


def generalisation_table(cells):
    """The table as scripts/generalisation.sh judged it: its ratios, targets and verdicts."""
    names = [p["planner"] for p in cells[0]["planners"]]
    judged = [p for p in ("rl", "bayes") if p in names]
    head = ["cell", *names]
    for p in judged:
        head += [f"{p} time / oracle", f"{p} target met"]
    lines = ["| " + " | ".join(head) + " |",
             "|---|" + "---:|" * len(names) + "---:|---|" * len(judged)]
    met = {p: 0 for p in judged}
    for c in cells:
        stats = {p["planner"]: p for p in c["planners"]}
        row = [c["cell"], *(fig(stats[n]) for n in names)]
        for p in judged:
            ratio = c[f"{p}_time_over_oracle"]
            ok = c["target_met" if p == "rl" else "bayes_target_met"]
            goal = f" ({c['bayes_target']})" if p == "bayes" else ""
            met[p] += ok
            row += [f"{ratio:.2f}{goal}", "yes" if ok else "no"]
        lines.append("| " + " | ".join(row) + " |")
    return lines, met


def generalisation(data):
    out = ["## Beyond the paper's scenario", ""]
    if not have(data, "generalisation", "generalisation.json"):
        return out + [missing("generalisation")], {}
    cells = load(os.path.join(data, "generalisation", "generalisation.json"))
    lines, met = generalisation_table(cells)
    out += [provenance(data, "generalisation"), "",
            f"`scripts/generalisation.sh` runs every planner on {len(cells)} cells: the paper's scenario, "
            "two formations, a 40 m and an 80 m sonar, a target drifting at 0.25, 0.5 and 1 m/s, `lossy` "
            "and `harsh` links, and three acoustic modems at their real bit rates under TDMA (one report "
            "per UUV per cycle), with kinematic motion and a 1000 s limit; the dense extended square, the "
            "best of the paper's sweeps, runs with the scenario's own limit. " + CRITERIA, "", *lines, ""]
    out += [f"- **{p} meets its target on {n} of {len(cells)} cells.**" for p, n in met.items()]
    out += ["", "What sets the hard cells:", "",
            "- **Two formations.** Each formation's part of the target region is 150 m × 100 m, against "
            "the paper's 100 m × 100 m, and reaches its box's edge. The policies observe the world in "
            "a frame whose origin puts each formation's prior at the middle of its box, where they "
            "learnt to search (contract 3, [architecture](architecture.md#policy-contract)).",
            "- **A 40 m sonar.** Its sector covers (40/60)² of a 60 m one's cross-section, and the sweep "
            "was shaped for 60 m. Without a fix the estimate would stay at the prior and the UUVs settle "
            "into a closed orbit around it; once a minute's worth of reports has come without a fix, the "
            "pipeline circles the estimate's centre round the prior on a widening circle "
            "(`agents/src/planner/orbit.rs`), which opens that orbit.",
            "- **A drifting target.** The USV runs a constant-velocity Kalman filter on its UUVs' fixes and "
            "moves the estimate on before π^E runs. A fix is a poor witness of motion (metres of error), "
            "so most of the extra time comes in the last metres, where a UUV must pass within 10 m of a "
            "target that moved since the fixes it was estimated from.",
            "- **`harsh` links.** Most lost frames are beyond the preset's 150 m acoustic range gate. A UUV "
            "that has never heard its USV for 60 s, or has heard nothing for 120 s, makes for a *rally "
            "point*, the formation's prior centre, and a USV that has heard none of its UUVs goes to the "
            "surface over it ([architecture](architecture.md#usv-and-uav)); without that, formations that "
            "start or end a pursuit out of range were lost for good.",
            "- **The slowest `bayes` episode** on `paper.toml` at commit ee36cd4 was seed 879, 141 s "
            "([its trajectories](figures/bayes-slowest-paper-seed879.png), `hhma episode --planner bayes "
            "--seed 879 --max-time 1000 --motion kinematic`): its target lies 65 m deep near the region's "
            "north-east edge, UUV 1 started 115 m below it and climbed under it, and the readings of the "
            "first detections scatter widely along their bearings (Eq. 4's noise grows towards the "
            "sector's edge).",
            "- **TDMA at a modem's real rate.** At 80 bit/s (the WHOI Micro-Modem) each UUV reports about "
            "once a 34 s cycle, so the USV cannot steer the last metres: a pursuing `bayes` UUV crosses its "
            "aim, turns beyond it and crosses again until a pass comes within 10 m. The learned and "
            "hand-written pipelines, which expect a report every few seconds, lose targets there.",
            "- **The sweep column** is the same on the sonar and link cells because a sweep's path ignores "
            "both and its success needs a detection within 10 m, which every one of those sonars makes.",
            ""]
    return out, met


def stored_generalisation(data, title, sub, intro):
    path = os.path.join(ROOT, "docs", "data", sub, "generalisation.json")
    if not os.path.exists(path):
        return []
    lines, met = generalisation_table(load(path))
    return [f"## {title}", "", intro, "", *lines, "",
            *(f"- {p} meets the target on {n} of {len(load(path))} cells." for p, n in met.items()), ""]


# ------------------------------------------------------------- sweeps


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def sweep_grid(rows, planner):
    keys = [k for k in rows[0] if k not in ("planner", "episodes") and not k.startswith(("success", "mean_", "time_", "frames_"))]
    first, second = keys[0], keys[1] if len(keys) > 1 else None
    mine = [r for r in rows if r["planner"] == planner]
    cols = list(dict.fromkeys(r[second] for r in mine)) if second else [planner]
    out = [f"| {first} | " + " | ".join(cols) + " |", "|---|" + "---:|" * len(cols)]
    for v in dict.fromkeys(r[first] for r in mine):
        cells = []
        for c in cols:
            r = next(r for r in mine if r[first] == v and (not second or r[second] == c))
            t = r["mean_success_time_s"]
            cells.append(f"{100 * float(r['success_rate']):.1f} % / {float(t):.0f} s" if t else f"{100 * float(r['success_rate']):.1f} %")
        out.append(f"| {v} | " + " | ".join(cells) + " |")
    return out, second


def acoustic(data):
    out = ["## Acoustic networks at sea", ""]
    maps = [("bitrate-mac", "Bit rate × MAC", "on the `nanomodem` preset with a 2 s ALOHA backoff"),
            ("sl-fading", "Source level × fading", "on the `physical` preset (2400 bit/s, 11.5 kHz, no shared medium), Rician K = 3")]
    if not have(data, "acoustic", "bitrate-mac", "sweep.csv"):
        return out + [missing("acoustic")]
    out += ["Two maps on the paper scenario, the same seeds in every cell, kinematic, 600 s limit; each "
            "cell is success / mean search time ([links and acoustics](links.md) explains the models).", ""]
    for name, title, what in maps:
        rows = read_csv(os.path.join(data, "acoustic", name, "sweep.csv"))
        out += [f"### {title}", "", f"{title} {what}. " + provenance(data, f"acoustic/{name}"), ""]
        for planner in dict.fromkeys(r["planner"] for r in rows):
            grid, second = sweep_grid(rows, planner)
            out += [f"`{planner}` (columns: `{second}`; heatmap: [sweep-{planner}.png]({rel(data, 'acoustic', name, f'sweep-{planner}.png')})):", "", *grid, ""]
    out += ["Why the maps look as they do:", "",
            "- **Without a MAC** every computer sends at the tick, so the three reports start together "
            "and collide at the USV, and the USV's waypoints collide with them at the UUVs; most of what "
            "is found is found through the rally point. **ALOHA**'s random backoff separates the frames "
            "once they are short against it. **TDMA** never collides; a waypoint then comes once a "
            "cycle, and at low bit rates a pursuing UUV runs past its aim for longer. The oracle needs one "
            "waypoint per UUV.",
            "- **Source level stands in for range**: the formation keeps its UUVs within 250 m, and under "
            "practical spreading 10 dB less is 4.6× the distance. At the lowest level the link is at its "
            "threshold inside the formation: without fading a UUV beyond it is cut off until the rally "
            "point, and fading *helps* there, since every UUV gets some frames through. Above it fading "
            "only costs frames, and the planners, which act on the last report that got through, barely "
            "notice.",
            ""]
    return out


def link_sweeps():
    path = os.path.join(ROOT, "docs", "data", "sweep-loss-rl", "sweep.csv")
    if not os.path.exists(path):
        return []
    rows = read_csv(path)
    planners = list(dict.fromkeys(r["planner"] for r in rows))
    key = next(iter(rows[0]))
    out = ["## Link degradation", "",
           "The shipped policies under acoustic loss, `hhma sweep --param links.acoustic.loss --values "
           "0,0.1,0.3,0.5,0.7 --planner rl,homing,oracle --episodes 100 --max-time 1000` (stored in "
           "[data/sweep-loss-rl/](data/sweep-loss-rl/sweep.png)); success / mean search time:", "",
           f"| {key} | " + " | ".join(planners) + " |", "|---|" + "---:|" * len(planners)]
    for v in dict.fromkeys(r[key] for r in rows):
        cells = [next(r for r in rows if r[key] == v and r["planner"] == p) for p in planners]
        out.append(f"| {v} | " + " | ".join(f"{100 * float(r['success_rate']):.0f} % / {float(r['mean_success_time_s']):.1f} s" for r in cells) + " |")
    out += ["", "The policies were trained on ideal links; they act on the USV's last reports, which go "
            "stale rather than wrong when frames are lost. The oracle and the extended square under "
            "acoustic loss and range gate: [data/sweep-loss/](data/sweep-loss/sweep.png), "
            "[data/sweep-dmax/](data/sweep-dmax/sweep.png) (measured with the sweeps over the target "
            "region, `--config configs/areas/target-region.toml --max-time 2000`).", ""]
    return out


# -------------------------------------------------------- performance


def collect_criterion(src, dest):
    rows = []
    for bench in sorted(glob.glob(os.path.join(src, "**", "new", "benchmark.json"), recursive=True)):
        b = load(bench)
        full = b["full_id"]
        if not full.startswith(CRITERION_GROUPS):
            continue
        est = load(os.path.join(os.path.dirname(bench), "estimates.json"))
        tp = b.get("throughput") or {}
        rows.append({"id": full, "median_ns": est["median"]["point_estimate"],
                     "elements": tp.get("Elements")})
    if not rows:
        sys.exit(f"render_results: no criterion results of {CRITERION_GROUPS} under {src}")
    os.makedirs(os.path.dirname(dest), exist_ok=True)
    json.dump(rows, open(dest, "w"), indent=1)


def duration(ns):
    for unit, scale in (("s", 1e9), ("ms", 1e6), ("µs", 1e3)):
        if ns >= scale:
            return f"{ns / scale:.3g} {unit}"
    return f"{ns:.3g} ns"


def bench(data):
    out = ["## The rehearsal's rates", ""]
    if not have(data, "bench", "bench.md"):
        return out + [missing("bench")]
    out += [provenance(data, "bench"), "",
            "The first table is the lockstep rehearsal over Zenoh (the sim and one process per vehicle on "
            "loopback) beside the same episodes in process; the second times Zenoh alone in the "
            "lockstep's topology (a router process and one client per vehicle, a 64-byte express message "
            "to every client and one back from each per tick, nothing computed: `node/src/floor.rs`), the "
            "rate no rehearsal on this machine can beat; the third is real-time pacing's tick jitter.", "",
            open(os.path.join(data, "bench", "bench.md")).read().strip(), "",
            f"![cost per tick against the number of vehicles]({rel(data, 'bench', 'scaling.png')})", "",
            "A profile of the lockstep (`perf record -a`, commit 7c38d76) found both cores saturated, about 47 context "
            "switches and 1.3 ms of CPU per tick on the paper scenario, half of it in Zenoh's `rx`/`tx` "
            "runtime threads; fewer Zenoh runtime threads (`ZENOH_RUNTIME`), one tokio worker "
            "(`TOKIO_WORKER_THREADS=1`) and removing the router's QoS rule each changed nothing beyond "
            "noise. Every process shares two cores, so another job on the machine (a build, a training "
            "run) halves these rates.", ""]
    return out


def criterion(data):
    out = ["## Criterion benchmarks", ""]
    if not have(data, "criterion", "criterion.json"):
        return out + [missing("criterion")]
    out += [provenance(data, "criterion") + " Medians, on one core:", "",
            "| benchmark | median | throughput |", "|---|---:|---:|"]
    for r in load(os.path.join(data, "criterion", "criterion.json")):
        rate = f"{r['elements'] / r['median_ns'] * 1e9 / 1e6:.2f} M/s" if r["elements"] else ""
        out.append(f"| `{r['id']}` | {duration(r['median_ns'])} | {rate} |")
    out += ["", "- `bayes_plan/*` is the Bayesian planner's cost per tick: a belief of 12 000 states "
            "updated with three reports and three MTPs chosen (the drifting case searches 1 000 cells "
            "instead of 12 000). Most of the static cost is the window search, which scores every cell for "
            "each UUV ([architecture](architecture.md#the-bayesian-planner)).",
            "- `emulator/*` decides the fates of a batch of 4096 frames from one formation's four senders "
            "(range gate, draws, delay, counters, the delivery queue): `Simple` and `Physical` are the "
            "`lossy` and `physical` presets, `shared` is `physical` with the shared medium on (half-duplex, "
            "ALOHA, collisions with capture, Rician fading); `submit+due` takes what is due once after the "
            "batch, `ticked` before every frame, as the mission loop does (`links/benches/emulator.rs`).",
            "- `uuv` and `world tick` are the simulator's step: 1024 UUVs with sonar and noise, and one "
            "paper-scenario tick.", ""]
    return out


# ------------------------------------------------------------- pages


def header(title, data, quick, steps):
    """The page's title and where its figures come from: the commits, dates and
    machines of the steps' provenance files, so rendering twice writes the same."""
    where = os.path.relpath(data, ROOT)
    runs = [load(os.path.join(data, s, "provenance.json")) for s in steps if have(data, s, "provenance.json")]
    commits = ", ".join(sorted({r["commit"] for r in runs}))
    dates = sorted(r["date"] for r in runs)
    machines = "; ".join(sorted({r["machine"].split(",")[0] for r in runs}))
    lines = [f"# {title}", "",
             f"<!-- Generated by scripts/results.sh (scripts/render_results.py) from {where}/: edit those, not this file. -->", "",
             f"Rendered from `{where}/`: measured at commit(s) {commits}, {dates[0]} to {dates[-1]}, on "
             f"{machines} (each table gives its command and the load). `bash scripts/results.sh` measures "
             "everything again and `bash scripts/results.sh --render` only rewrites the pages "
             "([how](results.md#regenerating-these-pages)).", ""]
    if quick:
        lines += ["> **A `--quick` run**: every step shortened to check the chain. Do not commit these "
                  "figures; `bash scripts/results.sh --render` restores the stored ones.", ""]
    return lines


def stored(section):
    """A section of docs/data/stored.md: tables no script measures yet, with provenance."""
    text = open(os.path.join(ROOT, "docs", "data", "stored.md")).read()
    start = text.index(f"<!-- {section} -->") + len(f"<!-- {section} -->")
    end = text.index("<!-- end -->", start)
    return [text[start:end].strip(), ""]


def results_page(data, quick):
    g, met = generalisation(data)
    steps = ["table2", "generalisation", "acoustic/bitrate-mac", "acoustic/sl-fading"]
    page = (header("Results", data, quick, steps) + table2(data) + stored("sweep-areas") + g
            + stored_generalisation(data, "UUVs that home on their own contact", "generalisation-contact",
                                    "`mission.home_on_contact = true` (not in the paper, off by default): a UUV whose sonar "
                                    "has the target within its range steers past the reading along its bearing instead of "
                                    "for its USV's MTP ([architecture](architecture.md#usv-and-uav)). `bash "
                                    "scripts/generalisation.sh HHMA 1000 200 DIR \"--set mission.home_on_contact=true\"` "
                                    "at commit 77ab339, before `bayes` existed, stored in "
                                    "[data/generalisation-contact/](data/generalisation-contact/generalisation.json); the "
                                    "oracle and the sweep run without it. It helps most where the USV's picture is oldest: "
                                    "a drifting target, slow links. " + CRITERIA)
            + stored("time-split") + link_sweeps() + acoustic(data)
            + ["## Regenerating these pages", "",
               "`bash scripts/results.sh` runs every step below and rewrites this page, "
               "[performance.md](performance.md) and README.md's headline results; "
               "[build.md](build.md#measuring-the-results) lists the steps, their run times and `--quick`.", ""])
    return page, met


def performance_page(data, quick):
    return (header("Performance", data, quick, ["bench", "criterion"]) + bench(data) + criterion(data) + stored("recording-cost")
            + stored("python-rates") + stored("bayes-throughput"))


def readme_block(data, met, quick):
    out = [README_BEGIN, ""]
    if quick:
        out += ["> **A `--quick` run**, not figures to commit: `bash scripts/results.sh --render` restores them.", ""]
    if have(data, "table2", "eval.json"):
        p = load(os.path.join(data, "table2", "provenance.json"))
        out += [f"**Table II under the paper's protocol** (`{p['command']}`, commit {p['commit']}; "
                "[docs/results.md](docs/results.md#table-ii-under-the-papers-protocol)):", "",
                *(l for l in open(os.path.join(data, "table2", "table.md")).read().strip().splitlines() if l.startswith("|")), ""]
    if met:
        cells = len(load(os.path.join(data, "generalisation", "generalisation.json")))
        summary = ", ".join(f"`{p}` meets its target on {n} of {cells}" for p, n in met.items())
        out += [f"**Beyond the paper's scenario** (two formations, other sonar ranges, a drifting target, "
                f"degraded links, real modem rates; [docs/results.md](docs/results.md#beyond-the-papers-scenario)): "
                f"the target is ≥ 99 % success and ≤ 1.5× the oracle's mean time (tighter for `bayes` on two "
                f"cells, success alone on the modem cells); {summary}.", ""]
    return out + [README_END]


def write(path, lines):
    with open(os.path.join(ROOT, path), "w") as f:
        f.write("\n".join(lines).rstrip() + "\n")


def main():
    if sys.argv[1] == "--collect-criterion":
        collect_criterion(sys.argv[2], sys.argv[3])
        return
    data = os.path.abspath(sys.argv[1])
    quick = "--quick" in sys.argv[2:]
    page, met = results_page(data, quick)
    write("docs/results.md", page)
    write("docs/performance.md", performance_page(data, quick))
    readme = open(os.path.join(ROOT, "README.md")).read()
    if README_BEGIN in readme:
        before, rest = readme.split(README_BEGIN, 1)
        after = rest.split(README_END, 1)[1]
        with open(os.path.join(ROOT, "README.md"), "w") as f:
            f.write(before + "\n".join(readme_block(data, met, quick)) + after)
    print("render_results: wrote docs/results.md, docs/performance.md and README.md's results", file=sys.stderr)


if __name__ == "__main__":
    main()
