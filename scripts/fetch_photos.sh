#!/usr/bin/env bash
# Real photos of people to try the demo's detector front end on, from Debian
# packages (never committed; data/photos/ is git-ignored):
#   opencv-doc       -> examples/data/messi5.jpg   (full body, football pitch)
#   python3-skimage  -> skimage/data/astronaut.png (upper body, Eileen Collins, NASA: public domain)
# Uses `apt-get download` (no root, nothing installed) and `dpkg-deb -x`.
#
#   bash scripts/fetch_photos.sh            # -> data/photos/{messi5.jpg,astronaut.png}
#   build/bin/demo --images data/photos --out out/photos
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-data/photos}
mkdir -p "$OUT"
if [ -f "$OUT/messi5.jpg" ] && [ -f "$OUT/astronaut.png" ]; then
  echo "[fetch_photos] $OUT already has messi5.jpg and astronaut.png"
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
cp "$(find_one messi5.jpg)" "$OUT/messi5.jpg.tmp" && mv "$OUT/messi5.jpg.tmp" "$OUT/messi5.jpg"
cp "$(find_one astronaut.png)" "$OUT/astronaut.png.tmp" && mv "$OUT/astronaut.png.tmp" "$OUT/astronaut.png"
echo "[fetch_photos] wrote $OUT/messi5.jpg and $OUT/astronaut.png"
