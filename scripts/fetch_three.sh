#!/usr/bin/env bash
# Fetches three.js for the demo's interactive 3D viewer (docs/demo.md, "3D
# viewer"; lib/demo/viewer.h) into third_party/three/ (git-ignored): the npm
# package three@0.147.0 (MIT, three.js authors). 0.147.0 is the last release
# that still ships the classic (non-module) examples/js/ scripts; ES modules
# do not load from file:// pages in Chromium, and the viewer must work from
# a folder opened with no server. The package is fetched with `npm pack` (no
# install, no scripts) into .cache/npm/, its SHA-256 and licence (package.json
# "license" and the LICENSE file, both MIT) are checked, and only three files
# are extracted, each checked against its SHA-256:
#   three.min.js        build/three.min.js (UMD: sets window.THREE)
#   OrbitControls.js    examples/js/controls/OrbitControls.js (THREE.OrbitControls)
#   LICENSE             the MIT licence, copied next to three.js wherever it goes
# Idempotent: verified files are kept; the tarball is kept in the cache.
#
#   bash scripts/fetch_three.sh           # THREE_DIR / NPM_CACHE_DIR override the folders
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib_npm_fetch.sh

VERSION="0.147.0"
PACKAGE="three@$VERSION"
TARBALL="three-$VERSION.tgz"
TARBALL_SHA256="03b50c0c820f7ae92010ce464200904c92214938ea7f751bd0e96e0499330988"
# (npm registry dist.shasum, SHA-1: 1974af9e8e0c1efb3a8561334d57c0b6c29a7951)
THREE_DIR=${THREE_DIR:-third_party/three}
CACHE_DIR=${NPM_CACHE_DIR:-.cache/npm}

# destination  member in the tarball  sha256
FILES=(
  "three.min.js package/build/three.min.js f34446bf875b5fb0dcd93819ffe1d9e182d46634ee855f5d904c6c4ac7cdbc95"
  "OrbitControls.js package/examples/js/controls/OrbitControls.js b4c6e53f98538535b11fd6655627d47fb5877b3ad972568bff0a7026c4b6d5c4"
  "LICENSE package/LICENSE fbf3943930dacbf56aabb8dc5d816440bd16aa6f4cc78ddbdf12106ee1807832"
)

all_ok=1
for entry in "${FILES[@]}"; do
  set -- $entry
  verified "$THREE_DIR/$1" "$3" || all_ok=0
done
if [ $all_ok = 1 ] && [ "$(cat "$THREE_DIR/VERSION" 2>/dev/null)" = "$VERSION" ]; then
  echo "[fetch_three] three.js $VERSION present and verified in $THREE_DIR"
  exit 0
fi

mkdir -p "$THREE_DIR"
npm_fetch_tarball fetch_three "$PACKAGE" "$TARBALL" "$CACHE_DIR" sha256 "$TARBALL_SHA256" "~9 MB" \
  "put $TARBALL (SHA-256 $TARBALL_SHA256) into $CACHE_DIR by hand and rerun"

tmp=$(mktemp -d "$THREE_DIR/.extract.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
members=(package/package.json)
for entry in "${FILES[@]}"; do
  set -- $entry
  members+=("$2")
done
tar -xzf "$CACHE_DIR/$TARBALL" -C "$tmp" "${members[@]}"

# Licence: the package must declare MIT and ship the MIT text. (The tarball is
# pinned, so this only fails if someone changes VERSION without looking.)
if ! grep -Eq '^[[:space:]]*"license"[[:space:]]*:[[:space:]]*"MIT"' "$tmp/package/package.json"; then
  echo "[fetch_three] error: $TARBALL: package.json does not declare \"license\": \"MIT\"" >&2
  exit 1
fi
if ! head -n 1 "$tmp/package/LICENSE" | grep -q '^The MIT License'; then
  echo "[fetch_three] error: $TARBALL: package/LICENSE is not the MIT licence" >&2
  exit 1
fi

for entry in "${FILES[@]}"; do
  set -- $entry
  if ! verified "$tmp/$2" "$3"; then
    echo "[fetch_three] error: $2 from $TARBALL fails its SHA-256 check" >&2
    exit 1
  fi
done
for entry in "${FILES[@]}"; do
  set -- $entry
  mv -f "$tmp/$2" "$THREE_DIR/$1"
done
echo "$VERSION" > "$THREE_DIR/VERSION"
echo "[fetch_three] three.js $VERSION (MIT) extracted into $THREE_DIR: three.min.js, OrbitControls.js, LICENSE"
