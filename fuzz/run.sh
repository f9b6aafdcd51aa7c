#!/usr/bin/env bash
# Bounded fuzz run of every target, one libFuzzer process each (no -jobs,
# no -fork), then copies any new crash, OOM or timeout input into
# fuzz/regressions/<target>/, where `cargo test` replays it on stable.
#
#   fuzz/run.sh [seconds-per-target] [target...]    (default: 240 s, all three)
#
# Needs a nightly toolchain and cargo-fuzz (`cargo install cargo-fuzz`).
# Exits non-zero when a target found something.
set -euo pipefail

cd "$(dirname "$0")/.."
secs="${1:-240}"
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    targets=(mcap_reader urdf_loader adapter_update)
fi

if [ ! -d fuzz/seeds/mcap_reader ]; then
    cargo +nightly run --manifest-path fuzz/Cargo.toml --example make_seeds
fi
cargo +nightly fuzz build

status=0
for t in "${targets[@]}"; do
    mkdir -p "fuzz/corpus/$t" "fuzz/artifacts/$t" "fuzz/regressions/$t"
    echo "=== $t: ${secs}s"
    # The first corpus directory receives new inputs; the others are only read.
    # Memory: the MCAP reader may allocate one chunk of up to 256 MiB (its
    # record length limit); anything beyond 512 MiB in one allocation is a bug.
    dict=()
    if [ -f "fuzz/dicts/$t.dict" ]; then
        dict=(-dict="fuzz/dicts/$t.dict")
    fi
    if ! cargo +nightly fuzz run "$t" \
        "fuzz/corpus/$t" "fuzz/seeds/$t" "fuzz/regressions/$t" -- \
        -max_total_time="$secs" -timeout=20 -rss_limit_mb=2048 -malloc_limit_mb=512 \
        -print_final_stats=1 "${dict[@]}" 2>&1 | tee "fuzz/artifacts/$t.log"; then
        status=1
    fi
    for f in "fuzz/artifacts/$t"/crash-* "fuzz/artifacts/$t"/oom-* "fuzz/artifacts/$t"/timeout-* "fuzz/artifacts/$t"/leak-*; do
        [ -f "$f" ] || continue
        name="$(basename "$f")"
        if [ ! -e "fuzz/regressions/$t/$name" ]; then
            cp "$f" "fuzz/regressions/$t/$name"
            echo "new $t input kept: fuzz/regressions/$t/$name"
            status=1
        fi
    done
done
exit "$status"
