#!/usr/bin/env bash
# Fuzz smoke for CI: each cargo-fuzz target for a short time over the committed
# corpus (fuzz/corpus/<target>/), so that a regression the kept inputs reach is
# caught on every change. Long runs are described in docs/robustness.md.
#
# Needs a nightly toolchain with cargo-fuzz (`cargo install cargo-fuzz`). When
# either is missing this says so and exits 0: the smoke is skipped, never failed,
# for want of tools. A finding (a crash, a timeout, an out-of-memory input) or a
# target that does not build fails it; libFuzzer writes the input to
# fuzz/artifacts/<target>/ and prints how to reproduce it.
#
# Usage: scripts/fuzz-smoke.sh [seconds per target, default 60]
#
# New inputs a run finds go to a scratch directory, not into the committed
# corpus: growing that is a deliberate step (`cargo fuzz cmin`, see
# docs/robustness.md).
set -euo pipefail
cd "$(dirname "$0")/.."

SECONDS_PER_TARGET=${1:-60}
# An input slower than this is a finding (the targets take about a millisecond).
TIMEOUT_S=30
TARGETS=(detect config)

if ! cargo +nightly --version >/dev/null 2>&1; then
    echo "fuzz smoke: skipped, no nightly toolchain (rustup toolchain install nightly)"
    exit 0
fi
if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
    echo "fuzz smoke: skipped, no cargo-fuzz (cargo install cargo-fuzz)"
    exit 0
fi
echo "fuzz smoke: $(cargo +nightly fuzz --version), $(cargo +nightly --version)"

scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT

for target in "${TARGETS[@]}"; do
    corpus=fuzz/corpus/$target
    if [[ ! -d $corpus ]]; then
        echo "fuzz smoke: no corpus at $corpus" >&2
        exit 1
    fi
    extra=()
    if [[ $target == config ]]; then
        extra=(-dict=fuzz/config.dict)
    fi
    mkdir -p "$scratch/$target"
    echo "== fuzz $target: ${SECONDS_PER_TARGET} s over $corpus ($(ls "$corpus" | wc -l) inputs)"
    log=$scratch/$target.log
    # The scratch directory comes first: libFuzzer writes new inputs there only.
    status=0
    cargo +nightly fuzz run "$target" "$scratch/$target" "$corpus" -- \
        -max_total_time="$SECONDS_PER_TARGET" -timeout="$TIMEOUT_S" \
        -print_final_stats=1 "${extra[@]}" >"$log" 2>&1 || status=$?
    # libFuzzer's start, end and totals; its progress lines stay in the log.
    grep -E '^(#[0-9]+ +(INITED|DONE)|stat::number_of_executed_units|stat::peak_rss_mb)' "$log" || true
    if [[ $status -ne 0 ]]; then
        tail -n 60 "$log" >&2
        echo "fuzz smoke: target $target failed (status $status); input in fuzz/artifacts/$target/" >&2
        exit "$status"
    fi
done
echo "fuzz smoke: no finding"
