# Optional LibTorch features, probed once per build folder (cached).
#
# MSHAPE_HAVE_GLOO: c10d's ProcessGroupGloo header compiles against this
# LibTorch and the gloo headers it finds. Debian's libtorch-dev with
# libgloo-dev: yes. PyTorch's pip wheels ship c10d's headers but not gloo's
# (and a system gloo of another snapshot does not match their ProcessGroupGloo),
# so there the build has no multi-process training (pipeline/distributed.h).
# Compile-only probe (no link), a few seconds on the first configure.
include(CheckCXXSourceCompiles)
if(NOT DEFINED MSHAPE_HAVE_GLOO)
  set(CMAKE_REQUIRED_LIBRARIES torch)
  set(CMAKE_REQUIRED_QUIET ON)
  set(_mshape_saved_type ${CMAKE_TRY_COMPILE_TARGET_TYPE})
  set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)
  check_cxx_source_compiles([=[
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>
#ifndef USE_C10D_GLOO
#error "LibTorch built without Gloo"
#endif
int probe() { return c10d::ProcessGroupGloo::Options::create()->threads; }
int main() { return 0; }
]=] MSHAPE_HAVE_GLOO)
  set(CMAKE_TRY_COMPILE_TARGET_TYPE ${_mshape_saved_type})
  unset(CMAKE_REQUIRED_LIBRARIES)
  unset(CMAKE_REQUIRED_QUIET)
  if(MSHAPE_HAVE_GLOO)
    message(STATUS "mshape: c10d Gloo available (multi-process training on)")
  else()
    message(STATUS "mshape: c10d Gloo headers not usable with this LibTorch: multi-process training off")
  endif()
endif()
