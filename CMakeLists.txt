cmake_minimum_required(VERSION 3.25)
project(mshape VERSION 0.1.0 LANGUAGES CXX)

# Probabilistic 3D human shape and pose from groups of unconstrained images
# (Sengupta, Budvytis, Cipolla, CVPR 2021), in C++17 on LibTorch.

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(MSHAPE_BUILD_TESTS "Build the unit tests" ON)
option(MSHAPE_BUILD_APPS "Build the applications" ON)
option(MSHAPE_FUZZ "Build libFuzzer targets (needs clang; enables ASan+UBSan)" OFF)
option(MSHAPE_USE_PCH "Precompile the torch API (lib/core/torch_api.h)" ON)

find_package(Torch REQUIRED)
include(cmake/dependencies.cmake)

include(cmake/mshape.cmake)

add_subdirectory(lib)
if(MSHAPE_BUILD_APPS)
  add_subdirectory(apps)
endif()
if(MSHAPE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(MSHAPE_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
