# Every third-party package the project builds against, torch aside (the top
# CMakeLists.txt finds Torch, whose CUDA or CPU flavour is the caller's
# choice). One home: scripts/gpu/prepare_carry.sh includes this file in its
# probe project, so the GPU carry is checked against exactly these calls.

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(spdlog REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(ZLIB REQUIRED)
find_package(JPEG REQUIRED)
find_package(Threads REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(CLI11 CONFIG REQUIRED)          # apps' command lines (core/cli.h)
find_package(nlohmann_json 3.10 REQUIRED)    # JSON files (io/json_file.h)

# mshape_find_c_library(<target> LIB <name> HEADER <path> [VERSION_HEADER <file>
#   VERSION_MACRO <macro> MIN_VERSION <x.y>])
# A plain C library by header and library file, as an imported target. Not
# pkg-config: it is not on every machine (the GPU image has none), and a
# prefix in CMAKE_PREFIX_PATH is then found like any CMake package.
# Not libzip's own CMake config either: Debian's also imports the
# zipcmp/zipmerge/ziptool programs, which libzip-dev does not ship, and fails
# without them.
function(mshape_find_c_library target)
  cmake_parse_arguments(A "" "LIB;HEADER;VERSION_HEADER;VERSION_MACRO;MIN_VERSION" "" ${ARGN})
  string(MAKE_C_IDENTIFIER "${A_LIB}" id)
  find_path(MSHAPE_${id}_INCLUDE_DIR "${A_HEADER}")
  find_library(MSHAPE_${id}_LIBRARY NAMES "${A_LIB}")
  if(NOT MSHAPE_${id}_INCLUDE_DIR OR NOT MSHAPE_${id}_LIBRARY)
    message(FATAL_ERROR "mshape: lib${A_LIB} not found (header ${A_HEADER}: "
            "${MSHAPE_${id}_INCLUDE_DIR}; library: ${MSHAPE_${id}_LIBRARY}); on Debian "
            "scripts/setup.sh installs it, elsewhere add its prefix to CMAKE_PREFIX_PATH")
  endif()
  if(A_VERSION_HEADER)
    file(STRINGS "${MSHAPE_${id}_INCLUDE_DIR}/${A_VERSION_HEADER}" line
         REGEX "#define ${A_VERSION_MACRO} \"[0-9.]+\"")
    string(REGEX REPLACE ".*\"([0-9.]+)\".*" "\\1" version "${line}")
    if(NOT version OR version VERSION_LESS A_MIN_VERSION)
      message(FATAL_ERROR "mshape: lib${A_LIB} ${version} found at "
              "${MSHAPE_${id}_INCLUDE_DIR}, need >= ${A_MIN_VERSION}")
    endif()
  endif()
  add_library(${target} UNKNOWN IMPORTED GLOBAL)
  set_target_properties(${target} PROPERTIES IMPORTED_LOCATION "${MSHAPE_${id}_LIBRARY}"
                        INTERFACE_INCLUDE_DIRECTORIES "${MSHAPE_${id}_INCLUDE_DIR}")
  message(STATUS "mshape: lib${A_LIB} ${version} ${MSHAPE_${id}_LIBRARY}")
endfunction()

# npz archives (io/npy_format.cpp).
mshape_find_c_library(libzip::zip LIB zip HEADER zip.h
                      VERSION_HEADER zipconf.h VERSION_MACRO LIBZIP_VERSION MIN_VERSION 1.7)
# A photo's EXIF focal length (io/exif.cpp).
mshape_find_c_library(libexif::exif LIB exif HEADER libexif/exif-data.h)
