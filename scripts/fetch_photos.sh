#!/usr/bin/env bash
# Real photos of people to try the demo's detector front end on, from Debian
# packages (never committed; data/photos/ is git-ignored):
#   opencv-doc       -> examples/data/messi5.jpg   (full body, football pitch)
#   python3-skimage  -> skimage/data/astronaut.png (upper body, Eileen Collins, NASA: public domain)
#   opencv-doc       -> examples/data/basketball1.png (grey, indoors: one man full body, a
#                       second cut by the right edge; a Middlebury optical-flow frame)
#   python3-skimage  -> skimage/data/camera.png    (grey, "cameraman": a man bent over a
#                       tripod, cut at the thighs; MIT, no known restrictions)
# The two grey photos are harder cases (no colour, truncation, a second person, a bent
# torso) used beside the first two to rank checkpoints (docs/training.md).
# Uses `apt-get download` (no root, nothing installed) and `dpkg-deb -x`.
#
#   bash scripts/fetch_photos.sh   # -> data/photos/{messi5.jpg,astronaut.png,basketball1.png,camera.png}
#   build/bin/demo --images data/photos --out out/photos
# A folder is one group, taken as ONE person (its shape is fused); for a
# result per photo, give each photo a folder of its own.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-data/photos}
mkdir -p "$OUT"
NAMES="messi5.jpg astronaut.png basketball1.png camera.png"
have_all=1
for n in $NAMES; do [ -f "$OUT/$n" ] || have_all=0; done
if [ "$have_all" = 1 ]; then
  echo "[fetch_photos] $OUT already has $NAMES"
  exit 0
fi
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
(
  cd "$WORK"
  # The skimage data files live in python3-skimage (arch: all) in Debian 12;
  # python3-skimage-lib holds the compiled parts and is not needed.
  # (the sandbox user _apt cannot write into a private temporary folder)
  apt-get -o APT::Sandbox::User=root download opencv-doc python3-skimage >/dev/null
)
for deb in "$WORK"/*.deb; do
  dpkg-deb -x "$deb" "$WORK/root"
done
find_one() {
  local f
  f=$(find "$WORK/root" -type f -name "$1" | head -n1)
  if [ -z "$f" ]; then
    echo "[fetch_photos] error: $1 not found in the downloaded packages" >&2
    exit 1
  fi
  echo "$f"
}
for n in $NAMES; do
  cp "$(find_one "$n")" "$OUT/$n.tmp" && mv "$OUT/$n.tmp" "$OUT/$n"
done
echo "[fetch_photos] wrote $NAMES to $OUT"
