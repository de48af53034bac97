#!/usr/bin/env bash
# Runs the cargo-fuzz targets of fuzz/ (see fuzz/README.md), one after the other on
# one core, each for MINUTES (default 1) from its committed corpus fuzz/corpus/<target>/
# and its seeds fuzz/seeds/<target>/ (new inputs go to the corpus, never to the seeds).
#
#   scripts/fuzz.sh [MINUTES] [TARGET...]      # no TARGET: every target
#
# Exits non-zero if any target crashed (a panic, a timeout or running out of memory),
# after printing where the reproducing input is. After a clean run a corpus that grew
# past 1 MB is minimised (cargo fuzz cmin) so what gets committed stays small; cmin
# renames every file, so it is not run on a corpus that is still small.
#
# Works on stable Rust: RUSTC_BOOTSTRAP=1 lets it take the sanitizer flags cargo-fuzz
# passes. Fuzz builds rebuild every dependency with those flags, so they use their own
# target dir ($HHMA_FUZZ_TARGET_DIR, default ~/.cache/hhma-fuzz-target).
# Environment: FUZZ_SANITIZER (address, the default, or none: about twice the
# executions/s), FUZZ_CMIN=1 to minimise the corpus whatever its size, FUZZ_CMIN=0 never.
set -euo pipefail
cd "$(dirname "$0")/.."

minutes="${1:-1}"
[ $# -gt 0 ] && shift
if ! [[ "$minutes" =~ ^[0-9]+$ ]] || [ "$minutes" -lt 1 ]; then
    echo "usage: scripts/fuzz.sh [MINUTES] [TARGET...]  (MINUTES a whole number ≥ 1)" >&2
    exit 2
fi

command -v cargo >/dev/null || { echo "error: cargo not found: install Rust (https://rustup.rs)" >&2; exit 1; }
if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "== installing cargo-fuzz"
    cargo install cargo-fuzz --locked
fi

export RUSTC_BOOTSTRAP=1
target_dir="${HHMA_FUZZ_TARGET_DIR:-$HOME/.cache/hhma-fuzz-target}"
sanitizer="${FUZZ_SANITIZER:-address}"
# Debug assertions on: overflow checks turn silent wrap-arounds into findings.
build_flags=(--release --debug-assertions --sanitizer "$sanitizer" --target-dir "$target_dir")

if [ $# -gt 0 ]; then
    targets=("$@")
else
    mapfile -t targets < <(cargo fuzz list)
fi

logs="$target_dir/fuzz-logs"
mkdir -p "$logs"
failed=()
for t in "${targets[@]}"; do
    corpus="fuzz/corpus/$t"
    seeds=()
    [ -d "fuzz/seeds/$t" ] && seeds=("fuzz/seeds/$t")
    artifacts="fuzz/artifacts/$t"
    mkdir -p "$corpus" "$artifacts"
    echo "== $t: building"
    cargo fuzz build "${build_flags[@]}" "$t"
    echo "== $t: fuzzing for $minutes min from $corpus ($(ls "$corpus" | wc -l) inputs) ${seeds[*]}"
    before=$(mktemp)
    ls "$artifacts" >"$before"
    log="$logs/$t.log"
    set +e
    cargo fuzz run "${build_flags[@]}" --jobs 1 "$t" "$corpus" "${seeds[@]}" -- \
        -max_total_time=$((minutes * 60)) -max_len=4096 -rss_limit_mb=2048 \
        -timeout=10 -print_final_stats=1 2>&1 | tee "$log" | grep -E --line-buffered "pulse|NEW_FUNC|DONE|ERROR|panicked|SUMMARY|Test unit written"
    rc=${PIPESTATUS[0]}
    set -e
    runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
    rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
    echo "== $t: ${runs:-?} executions, ${rate:-?} exec/s, log $log"
    new=$(ls "$artifacts" | comm -13 "$before" -)
    rm -f "$before"
    if [ "$rc" -ne 0 ]; then
        echo "== $t: FAILED (exit $rc)" >&2
        for a in $new; do
            echo "   artifact: $artifacts/$a" >&2
            echo "   reproduce: RUSTC_BOOTSTRAP=1 cargo fuzz run ${build_flags[*]} $t $artifacts/$a" >&2
        done
        failed+=("$t")
        continue
    fi
    size_kb=$(du -sk --apparent-size "$corpus" | cut -f1)
    if [ "${FUZZ_CMIN:-}" = 1 ] || { [ "${FUZZ_CMIN:-}" != 0 ] && [ "$size_kb" -gt 1024 ]; }; then
        echo "== $t: minimising the corpus"
        cargo fuzz cmin "${build_flags[@]}" "$t" "$corpus" >"$logs/$t.cmin.log" 2>&1 ||
            { echo "cmin failed, see $logs/$t.cmin.log" >&2; failed+=("$t (cmin)"); continue; }
    fi
    echo "== $t: corpus $(ls "$corpus" | wc -l) inputs, $(du -sh --apparent-size "$corpus" | cut -f1)"
done

if [ ${#failed[@]} -gt 0 ]; then
    echo "fuzzing found problems in: ${failed[*]}" >&2
    exit 1
fi
echo "== all targets ran clean: ${targets[*]}"
