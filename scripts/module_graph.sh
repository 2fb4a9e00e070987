#!/usr/bin/env bash
# Regenerates docs/images/module_graph.png (and .dot) from CMake's own view of
# the targets (`cmake --graphviz`), so the picture in docs/architecture.md is
# the dependency graph the build actually uses. A developer tool: needs
# graphviz (`apt-get install graphviz`), is never run by setup, build or tests.
#
#   bash scripts/module_graph.sh            # uses build/ (configured by setup.sh)
#   BUILD_DIR=out/b bash scripts/module_graph.sh
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
command -v dot >/dev/null || { echo "module_graph: graphviz's 'dot' not found (apt-get install graphviz)" >&2; exit 1; }
[ -f "$BUILD_DIR/CMakeCache.txt" ] || { echo "module_graph: $BUILD_DIR is not configured (run scripts/setup.sh)" >&2; exit 1; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
# Only our libraries: no external libraries, executables or test targets.
cat > "$BUILD_DIR/CMakeGraphVizOptions.cmake" <<'EOF'
set(GRAPHVIZ_EXTERNAL_LIBS FALSE)
set(GRAPHVIZ_EXECUTABLES FALSE)
set(GRAPHVIZ_INTERFACE_LIBS FALSE)
set(GRAPHVIZ_GENERATE_PER_TARGET FALSE)
set(GRAPHVIZ_GENERATE_DEPENDERS FALSE)
set(GRAPHVIZ_IGNORE_TARGETS "^tests_.*" "^fuzz_.*" ".*_pch$")
EOF
# Re-runs CMake's configure step in the build folder (quick); not while a
# build is running there.
(cd "$BUILD_DIR" && cmake --graphviz="$work/raw.dot" . >/dev/null)
# CMake's file has a legend and "mshape_x\n(mshape::x)" labels; keep just our
# modules and their edges (from the "// a -> b" comments), with tooling
# targets drawn dashed, then drop the transitive edges (tred) so the picture
# shows the layering. The runtime apps link everything above `demo_session`.
{
  echo 'digraph mshape {'
  echo '  rankdir=TB; node [shape=box, style=rounded, fontname=Helvetica, fontsize=12];'
  grep -oE '// mshape_[a-z_]+ -> mshape_[a-z_]+' "$work/raw.dot" |
    sed -E 's|// mshape_([a-z_]+) -> mshape_([a-z_]+)|  "\1" -> "\2";|' | sort -u
  grep -oE 'label = "mshape_[a-z_]+' "$work/raw.dot" | sed -E 's|label = "mshape_||' | grep -vx 'test_main' | sort -u |
    while read -r m; do
      case "$m" in
        testing|bodybuild) echo "  \"$m\" [style=\"rounded,dashed\", fontcolor=gray30];" ;;
        *) echo "  \"$m\";" ;;
      esac
    done
  echo '}'
} > "$work/named.dot"
mkdir -p docs/images
tred "$work/named.dot" > docs/images/module_graph.dot
dot -Tpng -Gdpi=100 docs/images/module_graph.dot -o docs/images/module_graph.png
echo "module_graph: wrote docs/images/module_graph.png and .dot"
