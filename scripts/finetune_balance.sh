#!/usr/bin/env bash
# Fine-tuning studies of docs/training.md, one change per run, seed 0, each run in
# runs/<suite>/<name> (git-ignored). A finished run is skipped, so the script can be
# rerun after an interruption.
#
# SUITE=stage2 (default), "Two-stage schedule: shape first, then pose": the
#   stage-2 checkpoint (30k steps at 64² + 20k at 96²: shape learnt, pose not;
#   INIT=/tmp/stage2.pt from `git show e62e311:data/checkpoints/default.pt`)
#   fine-tuned at 96² (configs/cpu_96.yaml) for STEPS (1500) steps, in runs/finetune.
# SUITE=stage3, "After stage 3: can shape come back?": the stage-3 default
#   checkpoint (data/checkpoints/default.pt) fine-tuned with its own recipe
#   (configs/cpu_96_retrain.yaml) for STEPS steps at a lower rate (cosine from
#   1e-4, 100 warm-up steps), in runs/stage4.
#
#   bash scripts/finetune_balance.sh                # ~12 min a run on a quiet 2-core machine
#   SUITE=stage3 bash scripts/finetune_balance.sh   # ~9 min a run
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS=${STEPS:-1500}
SUITE=${SUITE:-stage2}
case "$SUITE" in
  stage2) CONFIG=configs/cpu_96.yaml; DIR=runs/finetune; INIT=${INIT:-/tmp/stage2.pt}; EXTRA=() ;;
  stage3) CONFIG=configs/cpu_96_retrain.yaml; DIR=runs/stage4
          INIT=${INIT:-data/checkpoints/default.pt}
          EXTRA=(--set optim.lr=1e-4 --set optim.warmup_steps=100 --set runtime.threads=2) ;;
  *) echo "SUITE must be stage2 or stage3, got $SUITE" >&2; exit 2 ;;
esac
[ -f "$INIT" ] || { echo "$INIT: no such checkpoint (see the header of $0)" >&2; exit 1; }
mkdir -p "$DIR"
run() {
  local name=$1 steps=$2; shift 2
  if [ -f "$DIR/$name/val.csv" ] && grep -q "^$steps," "$DIR/$name/val.csv"; then
    echo "$name: done already"; return
  fi
  build/bin/train --config "$CONFIG" --out "$DIR/$name" --set init_weights="$INIT" \
    --set steps="$steps" --set val_every="$steps" --set checkpoint_every="$steps" \
    --set runtime.log_level=warn "${EXTRA[@]}" "$@" > "$DIR/$name.log" 2>&1
  echo "$name: $(tail -1 "$DIR/$name/val.csv")"
}
if [ "$SUITE" = stage3 ]; then
  run s0_control "$STEPS"
  run s1_vertex100 "$STEPS" --set loss.lambda_vertex=100
  run s2_lighter_pose "$STEPS" --set loss.lambda_glob=10 --set loss.lambda_2d=100
  exit 0
fi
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
