#!/usr/bin/env bash
# The loss-balance runs of docs/training.md ("Loss balance at equal compute"):
# configs/cpu.yaml for STEPS (2500) steps, seed 0, one change per run, each in
# runs/balance/<name> (git-ignored); a finished run is skipped, so the script
# can be rerun after an interruption. Add rows by adding `run` lines.
#
#   bash scripts/loss_balance.sh            # ~5 min a run on a quiet 2-core machine
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS=${STEPS:-2500}
mkdir -p runs/balance
run() {
  local name=$1; shift
  if [ -f "runs/balance/$name/val.csv" ] && grep -q "^$STEPS," "runs/balance/$name/val.csv"; then
    echo "$name: done already"; return
  fi
  build/bin/train --config configs/cpu.yaml --out "runs/balance/$name" --set steps="$STEPS" \
    --set val_every="$STEPS" --set checkpoint_every="$STEPS" --set runtime.log_level=warn "$@" \
    > "runs/balance/$name.log" 2>&1
  echo "$name: $(tail -1 "runs/balance/$name/val.csv")"
}
run a_today
run b_g30_2d300 --set loss.lambda_glob=30 --set loss.lambda_2d=300
run c_g30_2d300_6d --set loss.lambda_glob=30 --set loss.lambda_2d=300 --set network.head.rotation=6d
run d_g30_2d300_v30 --set loss.lambda_glob=30 --set loss.lambda_2d=300 --set loss.lambda_vertex=30
# Not yet run (docs/training.md):
# run e_g10_2d100 --set loss.lambda_glob=10 --set loss.lambda_2d=100
