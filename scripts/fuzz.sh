#!/usr/bin/env bash
# Builds and runs the libFuzzer target for the npy/npz parser under ASan+UBSan.
#   scripts/fuzz.sh [seconds]        (default 660; single process, 2 GB RSS cap)
# Builds straight from the torch-free sources with clang (a few seconds); the
# same target exists in CMake: CC=clang CXX=clang++ cmake -S . -B build-fuzz
#   -DMSHAPE_FUZZ=ON && cmake --build build-fuzz --target fuzz_npy
# Findings (crash-*, timeout-*, oom-*) land in tests/fuzz/findings/ (git-ignored);
# new interesting inputs go to build-fuzz/corpus, never to the committed seeds.
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-660}
out=build-fuzz
mkdir -p "$out/corpus" tests/fuzz/findings
clang++ -std=c++17 -g -O1 -Wall -Wextra -Wno-unused-parameter \
  -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer \
  -Ilib tests/fuzz/fuzz_npy.cpp lib/io/npy_format.cpp -lz -o "$out/fuzz_npy"
UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  "$out/fuzz_npy" -max_total_time="$secs" -rss_limit_mb=2048 -timeout=10 -max_len=16384 \
  -print_final_stats=1 -artifact_prefix=tests/fuzz/findings/ "$out/corpus" tests/fuzz/corpus
