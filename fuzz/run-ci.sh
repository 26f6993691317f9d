#!/usr/bin/env bash
# Builds the fuzz targets and runs each for a short time budget (FUZZ_SECONDS, default 20).
# Exits non-zero when a target crashes (panic, abort, timeout, out-of-memory); the crashing
# input is left in fuzz/artifacts/<target>/. Skips (exit 0) with a message only when the
# nightly toolchain or cargo-fuzz is missing.
#
# Usage: fuzz/run-ci.sh [TARGET...]      (default: every target)
set -u
cd "$(dirname "$0")"

budget="${FUZZ_SECONDS:-20}"
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    targets=(ply obj glb envi_header colmap_binary colmap_text database_blobs)
fi

if ! cargo +nightly --version >/dev/null 2>&1; then
    echo "fuzz: SKIPPED: no nightly toolchain (rustup toolchain install nightly)"
    exit 0
fi
if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
    echo "fuzz: SKIPPED: cargo-fuzz is not installed (cargo install cargo-fuzz)"
    exit 0
fi

# -O: optimised; -a: debug assertions and overflow checks, so an overflow is a crash.
flags=(-O -a)
failed=()
for t in "${targets[@]}"; do
    if ! cargo +nightly fuzz build "${flags[@]}" "$t"; then
        echo "fuzz: $t: BUILD FAILED"
        exit 1
    fi
done
for t in "${targets[@]}"; do
    # New inputs go to corpus/<t> (not committed); seeds/<t> holds the committed seeds.
    mkdir -p "corpus/$t"
    echo "fuzz: $t for ${budget} s"
    if ! cargo +nightly fuzz run "${flags[@]}" "$t" "corpus/$t" "seeds/$t" -- \
        -max_total_time="$budget" -rss_limit_mb=2048 -timeout=10 -print_final_stats=1; then
        echo "fuzz: $t: CRASH (see fuzz/artifacts/$t/)"
        failed+=("$t")
    fi
done
if [ ${#failed[@]} -ne 0 ]; then
    echo "fuzz: crashes in: ${failed[*]}"
    exit 1
fi
echo "fuzz: all ${#targets[@]} targets ran ${budget} s without a crash"
