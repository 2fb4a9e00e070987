#!/usr/bin/env bash
# Ranks model checkpoints by the demo's fit measure on real photos (issue #14).
#
#   bash scripts/rank_checkpoints.sh CKPT [CKPT ...]
#
# For every checkpoint (a model file, a training checkpoint or a run's step_XXXXXXXX.pt) it
# runs the demo on each photo of $PHOTOS (default data/photos, see scripts/fetch_photos.sh)
# ALONE, one folder per photo, since a folder is one group of one person, and on the sample
# group $SAMPLES (default data/samples) as a whole. It prints one markdown row per checkpoint
# and input: the mean distance of the mesh's COCO joints from the detected confident joints
# (fraction of the crop side) and the silhouette IoU, for the network alone and after the
# test-time refinement (docs/demo.md, "Fit measure"). Extra demo keys: SET="--set k=v ...".
# Outputs go to $OUT (default out/rank); each demo's log is beside its folder.
# Needs: build/bin/demo and jq (both from bash scripts/setup.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
PHOTOS=${PHOTOS:-data/photos}
SAMPLES=${SAMPLES:-data/samples}
OUT=${OUT:-out/rank}
SET=${SET:-}
if [ $# -eq 0 ]; then
  echo "usage: bash scripts/rank_checkpoints.sh CKPT [CKPT ...]" >&2
  exit 2
fi
command -v jq >/dev/null || { echo "[rank] error: jq not found (apt-get install jq)" >&2; exit 1; }
[ -x build/bin/demo ] || { echo "[rank] error: build/bin/demo missing (bash scripts/setup.sh)" >&2; exit 1; }
for c in "$@"; do
  [ -f "$c" ] || { echo "[rank] error: $c: no such checkpoint" >&2; exit 1; }
done
mkdir -p "$OUT"
STAGE=$(mktemp -d)
trap 'rm -rf "$STAGE"' EXIT
inputs=()
if [ -d "$PHOTOS" ]; then
  for p in "$PHOTOS"/*; do
    [ -f "$p" ] || continue
    name=$(basename "$p")
    mkdir -p "$STAGE/$name"
    ln -s "$(realpath "$p")" "$STAGE/$name/$name"
    inputs+=("$STAGE/$name")
  done
fi
[ -d "$SAMPLES" ] && inputs+=("$SAMPLES")
[ ${#inputs[@]} -gt 0 ] || { echo "[rank] error: no photos in $PHOTOS and no $SAMPLES" >&2; exit 1; }

# joint_distance is null when no joint was kept: "-".
fmt='def r(k): if . == null then "-" else (. * k | round / k | tostring) end;
     "\(.fit.joint_distance | r(1000)) / \(.fit.silhouette_iou | r(100))"'
echo "| checkpoint | input | network: joint distance / IoU | refined: joint distance / IoU |"
echo "|---|---|---|---|"
for c in "$@"; do
  # A training checkpoint is named by its run too (runs/A/checkpoints/step_N.pt -> A_step_N),
  # so two runs' step files do not share an output folder.
  tag=$(basename "$c" .pt)
  case "$c" in
    */checkpoints/step_*.pt) tag="$(basename "$(dirname "$(dirname "$c")")")_$tag" ;;
  esac
  mkdir -p "$OUT/$tag"
  for in_dir in "${inputs[@]}"; do
    name=$(basename "$in_dir")
    dest="$OUT/${tag}/${name}"
    # shellcheck disable=SC2086
    if ! build/bin/demo --images "$in_dir" --out "$dest" --set checkpoint="$c" $SET \
        >"$dest.log" 2>&1; then
      echo "| $tag | $name | failed: $(tail -n1 "$dest.log") | |"
      continue
    fi
    net=$(jq -r "$fmt" "$dest/results.json")
    ref=$(jq -r "if .refined and .refined.fit then (.refined | $fmt) else \"-\" end" \
      "$dest/results.json")
    echo "| $tag | $name | $net | $ref |"
  done
done
