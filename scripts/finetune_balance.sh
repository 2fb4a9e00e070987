#!/usr/bin/env bash
# Two-stage schedule runs of docs/training.md ("Two-stage schedule: shape first,
# then pose"): stage 1 is the default checkpoint (today's weights, 30k steps at
# 64² + 20k at 96²: shape learnt, pose not); stage 2 fine-tunes it at 96² for
# STEPS (1500) steps, seed 0, one change per run, each in runs/finetune/<name>
# (git-ignored). A finished run is skipped, so the script can be rerun after an
# interruption.
#
#   bash scripts/finetune_balance.sh        # ~12 min a run (96², ~80 samples/s) on a quiet 2-core machine
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS=${STEPS:-1500}
INIT=${INIT:-data/checkpoints/default.pt}
mkdir -p runs/finetune
run() {
  local name=$1 steps=$2; shift 2
  if [ -f "runs/finetune/$name/val.csv" ] && grep -q "^$steps," "runs/finetune/$name/val.csv"; then
    echo "$name: done already"; return
  fi
  build/bin/train --config configs/cpu_96.yaml --out "runs/finetune/$name" --set init_weights="$INIT" \
    --set steps="$steps" --set val_every="$steps" --set checkpoint_every="$steps" \
    --set runtime.log_level=warn "$@" > "runs/finetune/$name.log" 2>&1
  echo "$name: $(tail -1 "runs/finetune/$name/val.csv")"
}
# The starting point: one step at a vanishing rate = the default checkpoint's own figures.
run f0_start 1 --set optim.lr=1e-12 --set optim.warmup_steps=0
run f1_today "$STEPS"
run f2_g30_2d300 "$STEPS" --set loss.lambda_glob=30 --set loss.lambda_2d=300
# The retraining's data changes together (issue #14, points 3-5): the in-the-wild
# pose sampler (configs/cpu_wild.yaml) and inference framing + self-occlusion
# visibility (configs/cpu_framed.yaml).
run f3_g30_2d300_wild_framed "$STEPS" --set loss.lambda_glob=30 --set loss.lambda_2d=300 \
  --set synth.pose_sampler.family_weights="[0.10,0.10,0.08,0.08,0.06,0.08,0.07,0.05,0.06,0.06,0.07,0.12,0.07]" \
  --set synth.pose_sampler.mirror_probability=0.5 --set synth.pose_sampler.min_std=0.06 \
  --set synth.framing.enabled=true --set synth.augment.visibility_own_part=true
