#!/usr/bin/env bash
# Short fuzz runs of every target in fuzz/ (libFuzzer through cargo-fuzz, nightly toolchain).
#   tools/fuzz.sh [SECONDS_PER_TARGET] [TARGET...]     default: 60 seconds, every target
# Seeds are regenerated into fuzz/corpus/<target> (not committed) by examples/fuzz_seeds.rs;
# crashes land in fuzz/artifacts/<target>. Each input is at most 64 KiB and any single
# allocation over 256 MiB counts as a crash (a loader that believes a header's counts).
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-60}
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    targets=(mesh_obj mesh_off mesh_ply manifest config cache_entry)
fi
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
cargo run --release --quiet --example fuzz_seeds -- fuzz/corpus
for t in "${targets[@]}"; do
    echo "== $t: ${secs}s"
    cargo +nightly fuzz run "$t" "fuzz/corpus/$t" -- \
        -max_total_time="$secs" -max_len=65536 -malloc_limit_mb=256 -rss_limit_mb=2048 \
        -print_final_stats=1 2>&1 | grep -E "^(stat::number_of_executed_units|stat::peak_rss_mb|#[0-9]+ *DONE)|SUMMARY|ERROR|panicked" || true
    if [ -n "$(find "fuzz/artifacts/$t" -maxdepth 1 -type f 2>/dev/null)" ]; then
        echo "!! $t found inputs that fail: fuzz/artifacts/$t"
        status=1
    fi
done
exit ${status:-0}
