#!/usr/bin/env bash
# Data-parallel training on one machine: N processes of build/bin/train, one
# rank each, over Gloo on localhost (lib/pipeline/distributed.h).
#   scripts/train_multiproc.sh N --config configs/cpu.yaml --out runs/dp [--set k=v ...]
# Every rank reads the same config; rank 0 writes the outputs; ^C stops all
# ranks at the same step after rank 0 has saved a checkpoint. On several
# machines run build/bin/train yourself with --world-size/--rank/--master.
set -euo pipefail
if [[ $# -lt 1 || ! "$1" =~ ^[0-9]+$ || "$1" -lt 1 ]]; then
  echo "usage: $0 N train-args... (N >= 1 processes)" >&2
  exit 2
fi
n=$1
shift
bin=${MSHAPE_TRAIN:-build/bin/train}
[[ -x "$bin" ]] || { echo "$0: $bin not found (run scripts/setup.sh first)" >&2; exit 1; }
port=${MSHAPE_MASTER_PORT:-$((29500 + RANDOM % 1000))}
pids=()
trap 'kill -INT "${pids[@]}" 2>/dev/null || true' INT TERM
for ((r = 0; r < n; r++)); do
  "$bin" "$@" --world-size "$n" --rank "$r" --master "127.0.0.1:$port" &
  pids+=($!)
done
status=0
for p in "${pids[@]}"; do
  # `wait` returns early when the trap fires; wait again until the rank exits.
  while true; do
    rc=0
    wait "$p" || rc=$?
    kill -0 "$p" 2>/dev/null || break
  done
  [[ $rc -ne 0 ]] && status=$rc
done
exit "$status"
