#!/usr/bin/env bash
# Builds and runs a libFuzzer target under ASan+UBSan, single process, 2 GB RSS cap.
#   scripts/fuzz.sh [npy] [seconds]      (defaults: npy, 660)
# npy fuzzes lib/io/npy_format.cpp (parse_npy/parse_npz), the parsing that is
# still ours (JSON is nlohmann's). Builds straight from the torch-free sources
# with clang (a few seconds); the same target exists in CMake:
#   CC=clang CXX=clang++ cmake -S . -B build-fuzz -DMSHAPE_FUZZ=ON && cmake --build build-fuzz --target fuzz_npy
# Findings (crash-*, timeout-*, oom-*) land in tests/fuzz/findings/ (git-ignored);
# new interesting inputs go to build-fuzz/corpus_<target>, never to the committed seeds.
set -euo pipefail
cd "$(dirname "$0")/.."
target=${1:-npy}
secs=${2:-660}
case "$target" in
  npy) srcs="lib/io/npy_format.cpp"; seeds=tests/fuzz/corpus ;;
  *) echo "usage: $0 [npy] [seconds]" >&2; exit 2 ;;
esac
out=build-fuzz
mkdir -p "$out/corpus_$target" tests/fuzz/findings
# shellcheck disable=SC2086
clang++ -std=c++17 -g -O1 -Wall -Wextra -Wno-unused-parameter \
  -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer \
  -Ilib "tests/fuzz/fuzz_$target.cpp" $srcs -lzip -lz -o "$out/fuzz_$target"
UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  "$out/fuzz_$target" -max_total_time="$secs" -rss_limit_mb=2048 -timeout=10 -max_len=16384 \
  -print_final_stats=1 -artifact_prefix=tests/fuzz/findings/ "$out/corpus_$target" "$seeds"
