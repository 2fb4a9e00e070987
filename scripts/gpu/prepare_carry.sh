#!/usr/bin/env bash
# Prepares .gpu_carry/ on this Debian 12 machine: every non-torch dependency of
# the build (headers, CMake configs, shared libraries) for the GPU machine,
# which has CUDA, CMake, ninja and pip PyTorch but none of our Debian packages
# and cannot fetch anything. The device tool's `carry` parameter takes the
# folder along (docs/gpu.md); scripts/gpu/run.sh uses it there.
#
#   bash scripts/gpu/prepare_carry.sh          # (re)builds .gpu_carry/, prints its size
#   CARRY=/tmp/c bash scripts/gpu/prepare_carry.sh
#
# What it does: `apt-get download` of the -dev and runtime packages, `dpkg -x`
# into .gpu_carry/root, pruning (docs, man pages, static libraries, OpenCV's
# CUDA headers), then the closure of the shared libraries' NEEDED entries:
# each missing soname is looked up here with `dpkg -S` and its package added,
# except GDAL, GDCM, OpenEXR, GLX, BLAS and LAPACK, which OpenCV links but
# this project never reaches through it; they get stub libraries (scripts/gpu/carry_tool.py). OpenCV's own
# CMake config lists ~60 modules whose files must exist, so the carry holds a
# small OpenCVConfig.cmake for core, imgproc and imgcodecs instead.
# Finally it configures a CMake probe project against the carry alone
# (system paths off) and runs a PNG/JPEG round trip linked against it.
# Fails if the carry plus the tracked working tree exceed the device tool's
# 64 MiB.
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT_DIR=$(pwd)
CARRY=${CARRY:-.gpu_carry}
LIMIT_MIB=64
ARCH=x86_64-linux-gnu

PACKAGES=(
  # -dev: headers, .so links, CMake configs (find_package in CMakeLists.txt)
  libyaml-cpp-dev libspdlog-dev libfmt-dev libeigen3-dev catch2 zlib1g-dev
  libjpeg62-turbo-dev libopencv-core-dev libopencv-imgproc-dev libopencv-imgcodecs-dev
  libcli11-dev nlohmann-json3-dev libzip-dev libexif-dev
  # runtime libraries of those
  libyaml-cpp0.7 libspdlog1.10 libfmt9 zlib1g libjpeg62-turbo
  libopencv-core406 libopencv-imgproc406 libopencv-imgcodecs406 libzip4 libexif12
)
# Linked by OpenCV, never called by this project (JPEG/PNG only).
# BLAS/LAPACK: OpenCV calls them only in solve/invert/SVD/gemm paths the
# project never takes (its OpenCV use: imread/imwrite/imencode/imdecode,
# resize, warpAffine, cvtColor, drawing, connected components); the real
# ones would bring libgfortran and 10 MB.
STUBS=(libgdal.so.32 libgdcmMSFF.so.3.0 libgdcmDSED.so.3.0 libOpenEXR-3_1.so.30 libGLX.so.0
       libblas.so.3 liblapack.so.3)

rm -rf "$CARRY"
mkdir -p "$CARRY/debs" "$CARRY/root"
chmod 777 "$CARRY/debs"  # apt's _apt user writes there
DEST=$CARRY/root
LIBDIR=$DEST/usr/lib/$ARCH

download() {
  (cd "$CARRY/debs" && apt-get download "$@" 2>&1 | grep -v "^W: Download is performed unsandboxed" || true)
  for p in "$@"; do
    local f
    f=$(ls "$CARRY/debs/${p}"_*.deb 2>/dev/null | head -n1 || true)
    [ -n "$f" ] || { echo "prepare_carry: apt-get download $p failed" >&2; exit 1; }
    dpkg -x "$f" "$DEST"
  done
}

echo "[carry] downloading ${#PACKAGES[@]} packages"
download "${PACKAGES[@]}"

# The closure of NEEDED: packages of missing sonames, as installed here.
for round in 1 2 3 4 5 6; do
  mapfile -t missing < <(python3 scripts/gpu/carry_tool.py missing "$DEST" "${STUBS[@]}")
  [ ${#missing[@]} -eq 0 ] && break
  pkgs=()
  for so in "${missing[@]}"; do
    pkg=$(dpkg -S "/usr/lib/$ARCH/$so" "/lib/$ARCH/$so" 2>/dev/null | head -n1 | cut -d: -f1 || true)
    [ -n "$pkg" ] || { echo "prepare_carry: no installed package provides $so" >&2; exit 1; }
    pkgs+=("$pkg")
  done
  mapfile -t pkgs < <(printf '%s\n' "${pkgs[@]}" | sort -u)
  echo "[carry] round $round: ${missing[*]} -> ${pkgs[*]}"
  download "${pkgs[@]}"
done

echo "[carry] pruning"
# Some runtime packages install into /lib (no usrmerge in package paths); one
# library folder, and links relative to it.
if [ -d "$DEST/lib/$ARCH" ]; then
  mkdir -p "$LIBDIR"
  cp -a "$DEST/lib/$ARCH/." "$LIBDIR/"
  rm -rf "$DEST/lib"
fi
find "$DEST" -lname '/*' | while read -r link; do
  target=$(readlink "$link")
  ln -sfn "$(basename "$target")" "$link"
done
rm -rf "$DEST/usr/share/doc" "$DEST/usr/share/man" "$DEST/usr/share/lintian" \
       "$DEST/usr/share/bug" "$DEST/usr/share/info" "$DEST/usr/share/gdb" \
       "$DEST/usr/include/opencv4/opencv2/core/cuda" "$DEST/usr/share/Catch2" \
       "$DEST/usr/include/eigen3/unsupported" "$DEST/usr/lib/$ARCH/cmake/opencv4" \
       "$DEST/usr/share/pkgconfig" "$DEST/usr/lib/$ARCH/pkgconfig" "$DEST/etc"
find "$DEST" -name '*.a' ! -name 'libCatch2WithMain.a' -delete  # Catch2's config lists it
# The real libraries of the stubs may have come in as dependencies; drop them.
for so in "${STUBS[@]}"; do rm -f "$LIBDIR/$so"; done

echo "[carry] stubs"
python3 scripts/gpu/carry_tool.py stubs "$DEST" "$LIBDIR" "${STUBS[@]}"
python3 scripts/gpu/carry_tool.py check "$DEST" "${STUBS[@]}"

# OpenCV: a config for the three modules the project links.
OCV_VERSION=$(dpkg-deb -f "$(ls "$CARRY"/debs/libopencv-core406_*.deb)" Version | sed 's/+.*//')
mkdir -p "$LIBDIR/cmake/opencv4"
cat >"$LIBDIR/cmake/opencv4/OpenCVConfig.cmake" <<EOF
# Written by scripts/gpu/prepare_carry.sh: OpenCV ${OCV_VERSION} core, imgproc
# and imgcodecs from Debian 12 packages (the full config lists every module).
get_filename_component(_ocv_prefix "\${CMAKE_CURRENT_LIST_DIR}/../../../.." ABSOLUTE)
set(OpenCV_VERSION ${OCV_VERSION})
set(OpenCV_INCLUDE_DIRS "\${_ocv_prefix}/include/opencv4")
set(OpenCV_LIBS opencv_core opencv_imgproc opencv_imgcodecs)
foreach(_m core imgproc imgcodecs)
  if(NOT TARGET opencv_\${_m})
    add_library(opencv_\${_m} SHARED IMPORTED)
    set_target_properties(opencv_\${_m} PROPERTIES
      IMPORTED_LOCATION "\${_ocv_prefix}/lib/${ARCH}/libopencv_\${_m}.so.406"
      IMPORTED_SONAME "libopencv_\${_m}.so.406"
      INTERFACE_INCLUDE_DIRECTORIES "\${OpenCV_INCLUDE_DIRS}")
  endif()
endforeach()
foreach(_c \${OpenCV_FIND_COMPONENTS})
  if(NOT _c MATCHES "^(core|imgproc|imgcodecs)\$")
    set(OpenCV_FOUND FALSE)
    set(OpenCV_NOT_FOUND_MESSAGE "the GPU carry has OpenCV core, imgproc and imgcodecs only (asked for \${_c})")
    return()
  endif()
endforeach()
set(OpenCV_FOUND TRUE)
EOF
cat >"$LIBDIR/cmake/opencv4/OpenCVConfigVersion.cmake" <<EOF
set(PACKAGE_VERSION ${OCV_VERSION})
if(PACKAGE_FIND_VERSION VERSION_GREATER PACKAGE_VERSION)
  set(PACKAGE_VERSION_COMPATIBLE FALSE)
else()
  set(PACKAGE_VERSION_COMPATIBLE TRUE)
endif()
EOF

# Environment for run.sh: prefix and library path.
cat >"$CARRY/env.sh" <<'EOF'
# Sourced by scripts/gpu/run.sh: the carried Debian prefix first in CMake's
# search path, its libraries on the loader path (the binaries also get it as
# an RPATH through CMake's default build RPATH).
_carry_root="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/root/usr"
export MSHAPE_CARRY_PREFIX="$_carry_root"
export LD_LIBRARY_PATH="$_carry_root/lib/x86_64-linux-gnu${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
EOF
rm -rf "$CARRY/debs"

# Probe: the find_package calls of CMakeLists.txt (torch aside) against the
# carry alone, and a PNG/JPEG round trip through the carried OpenCV.
PROBE=$(mktemp -d)
trap 'rm -rf "$PROBE"' EXIT
cat >"$PROBE/CMakeLists.txt" <<'EOF'
cmake_minimum_required(VERSION 3.25)
project(carry_probe LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
# The project's own dependency list (torch aside), so that nothing it finds
# is missed here.
include(${MSHAPE_ROOT}/cmake/dependencies.cmake)
find_package(Catch2 REQUIRED)
include(Catch)
foreach(v ZLIB_INCLUDE_DIRS JPEG_INCLUDE_DIRS OpenCV_INCLUDE_DIRS Eigen3_DIR spdlog_DIR yaml-cpp_DIR
          Catch2_DIR CLI11_DIR nlohmann_json_DIR MSHAPE_zip_LIBRARY MSHAPE_exif_LIBRARY)
  message(STATUS "probe ${v}=${${v}}")
endforeach()
add_executable(probe probe.cpp)
target_link_libraries(probe PRIVATE ${OpenCV_LIBS} spdlog::spdlog yaml-cpp ZLIB::ZLIB JPEG::JPEG
                      Eigen3::Eigen CLI11::CLI11 nlohmann_json::nlohmann_json libzip::zip
                      libexif::exif)
EOF
cat >"$PROBE/probe.cpp" <<'EOF'
#include <CLI/CLI.hpp>
#include <Eigen/Dense>
#include <libexif/exif-data.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>
#include <yaml-cpp/yaml.h>
#include <zip.h>
#include <zlib.h>
#include <cstdio>
#include <vector>
int main() {
  cv::Mat m(32, 48, CV_8UC3, cv::Scalar(10, 200, 30));
  cv::circle(m, {20, 16}, 8, cv::Scalar(255, 0, 0), -1);
  for (const char* ext : {".png", ".jpg"}) {
    std::vector<uchar> buf;
    if (!cv::imencode(ext, m, buf)) return 1;
    cv::Mat back = cv::imdecode(buf, cv::IMREAD_COLOR);
    if (back.rows != 32 || back.cols != 48) return 2;
  }
  YAML::Node n = YAML::Load("a: 3");
  Eigen::Matrix3d r = Eigen::Matrix3d::Identity();
  const auto j = nlohmann::json::parse(R"({"b": 4})");
  CLI::App app("probe");
  ExifData* ed = exif_data_new();
  if (ed == nullptr) return 3;
  exif_data_unref(ed);
  spdlog::info("carry probe: opencv {} png+jpeg ok, yaml a={}, json b={}, zlib {}, libzip {}, "
               "eigen {}, libexif ok", CV_VERSION, n["a"].as<int>(), j["b"].get<int>(),
               zlibVersion(), zip_libzip_version(), r.trace());
  return 0;
}
EOF
echo "[carry] probe: configure against the carry alone"
cmake -S "$PROBE" -B "$PROBE/b" -G Ninja -DCMAKE_BUILD_TYPE=Release -DMSHAPE_ROOT="$ROOT_DIR" \
  -DCMAKE_PREFIX_PATH="$ROOT_DIR/$DEST/usr" -DCMAKE_FIND_USE_CMAKE_SYSTEM_PATH=OFF \
  -DCMAKE_FIND_USE_SYSTEM_ENVIRONMENT_PATH=OFF -DCMAKE_MAKE_PROGRAM="$(command -v ninja)" \
  -DCMAKE_CXX_COMPILER="$(command -v g++)" >"$PROBE/configure.log" 2>&1 \
  || { cat "$PROBE/configure.log"; echo "prepare_carry: probe configure failed" >&2; exit 1; }
grep "probe " "$PROBE/configure.log" | sed 's/^-- /  /'
if grep "probe " "$PROBE/configure.log" | grep -v "$ROOT_DIR/$DEST" | grep -q .; then
  echo "prepare_carry: a package was found outside the carry (above)" >&2; exit 1
fi
cmake --build "$PROBE/b" >"$PROBE/build.log" 2>&1 || { cat "$PROBE/build.log"; exit 1; }
# Only the carry and the base system on the loader path: every OpenCV
# dependency must resolve inside the carry.
LD_LIBRARY_PATH="$ROOT_DIR/$LIBDIR" ldd "$PROBE/b/probe" >"$PROBE/ldd.txt"
outside=$(grep "=>" "$PROBE/ldd.txt" | grep -v "$ROOT_DIR/$LIBDIR" |
          grep -Ev "lib(c|m|dl|pthread|rt|stdc\+\+|gcc_s)\.so" || true)
if [ -n "$outside" ]; then
  echo "prepare_carry: the probe loads libraries from outside the carry:" >&2
  echo "$outside" >&2
  exit 1
fi
LD_LIBRARY_PATH="$ROOT_DIR/$LIBDIR" "$PROBE/b/probe"

carry_kib=$(du -sk "$CARRY" | cut -f1)
tree_kib=$(( $(git ls-files -z | xargs -0 du -cb 2>/dev/null | tail -n1 | cut -f1) / 1024 ))
total_kib=$((carry_kib + tree_kib))
printf '[carry] %s: %.1f MiB (%d files); tracked tree %.1f MiB; together %.1f MiB of %d MiB\n' \
  "$CARRY" "$(echo "$carry_kib/1024" | bc -l)" "$(find "$CARRY" -type f | wc -l)" \
  "$(echo "$tree_kib/1024" | bc -l)" "$(echo "$total_kib/1024" | bc -l)" "$LIMIT_MIB"
if [ "$total_kib" -gt $((LIMIT_MIB * 1024)) ]; then
  echo "prepare_carry: over the device tool's ${LIMIT_MIB} MiB" >&2
  exit 1
fi
