#!/bin/bash
# Side-by-side body-layer throughput: ours vs the smplx peer, interleaved.
# Usage: scripts/compare_body_bench.sh [BENCH=build/bin/bench] [SMPLX_SRC=../peers_src/smplx] [ROUNDS=3]
# Prints one block per round: our B=32 one-thread lines, the peer as given, and the peer with
# OPENBLAS_NUM_THREADS=1 (torch.set_num_threads does not limit OpenBLAS). Quote ratios of medians.
set -euo pipefail
BENCH=${1:-build/bin/bench}
SMPLX=${2:-../peers_src/smplx}
ROUNDS=${3:-3}
PEER=$(dirname "$0")/../../shared/peers/peer_smplx_bench.py
for i in $(seq "$ROUNDS"); do
  echo "## round $i loadavg $(cut -d' ' -f1-3 /proc/loadavg)"
  "$BENCH" body --threads 1 --batches 32 --only full 2>/dev/null | grep '^body'
  /usr/bin/python3 "$PEER" "$SMPLX" 1 | grep 'B=32' | sed 's/^/peer /'
  OPENBLAS_NUM_THREADS=1 /usr/bin/python3 "$PEER" "$SMPLX" 1 | grep 'B=32' | sed 's/^/peer_blas1 /'
done
echo "## end loadavg $(cut -d' ' -f1-3 /proc/loadavg)"
