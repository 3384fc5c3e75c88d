#!/usr/bin/env bash
# Builds the libFuzzer targets with clang (ASan + UBSan) in build-fuzz/ and fuzzes one of them.
# Usage: scripts/fuzz.sh TARGET [MINUTES] [JOBS]
#   TARGET: telemetry | parsers | map_import | aligner | requests
# New inputs that reach new code go to build-fuzz/corpus/TARGET (seeded from fuzz/corpus/TARGET);
# a crash leaves crash-* in build-fuzz/: copy it into fuzz/corpus/TARGET, where CTest replays it
# on every run, and fix it. Prints executions and coverage at the end (and in fuzz-TARGET.log).
set -euo pipefail
target=${1:?usage: $0 telemetry|parsers|map_import|aligner|requests [MINUTES] [JOBS]}
minutes=${2:-10}
jobs=${3:-1}
root=$(cd "$(dirname "$0")/.." && pwd)
"$root/scripts/setup.sh" --fuzz
build="$root/build-fuzz"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
  -DREGOLITH_FUZZ=ON -DREGOLITH_SANITIZE=ON -DREGOLITH_BUILD_BENCH=OFF > /dev/null
cmake --build "$build" --target "$target"
mkdir -p "$build/corpus/$target"
cp -n "$root/fuzz/corpus/$target/"* "$build/corpus/$target/" 2>/dev/null || true
cd "$build"
# Each fuzz job is single-threaded; the ASan/UBSan reports abort on the first error.
export ASAN_OPTIONS=abort_on_error=1:detect_leaks=0 UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
"./fuzz/$target" -max_total_time=$((minutes * 60)) -jobs="$jobs" -workers="$jobs" \
  -max_len=65536 -timeout=10 -rss_limit_mb=4096 -print_final_stats=1 \
  "corpus/$target" 2>&1 | tee "fuzz-$target.log" | grep -E "^#|stat::|ERROR|crash" | tail -20
