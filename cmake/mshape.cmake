# Project-wide helpers: warnings, the shared torch precompiled header, library
# and test declaration functions.

if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  set(MSHAPE_WARNINGS -Wall -Wextra -Wno-unused-parameter)
endif()

if(MSHAPE_FUZZ)
  set(MSHAPE_SANITIZE -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_compile_options(${MSHAPE_SANITIZE})
  add_link_options(${MSHAPE_SANITIZE})
  set(MSHAPE_USE_PCH OFF)
endif()

# One precompiled header shared by every torch-using target (REUSE_FROM), so
# the torch API is parsed once per build instead of once per translation unit.
# It holds lib/core/torch_api.h, not <torch/torch.h>: GCC redoes a PCH's
# pending template instantiations in every TU, ~8.5 s each for torch/torch.h
# against ~3 s for torch_api.h (see that header).
if(MSHAPE_USE_PCH)
  add_library(mshape_pch OBJECT ${PROJECT_SOURCE_DIR}/cmake/pch.cpp)
  target_link_libraries(mshape_pch PUBLIC torch)
  target_compile_options(mshape_pch PRIVATE ${MSHAPE_WARNINGS})
  target_precompile_headers(mshape_pch PRIVATE ${PROJECT_SOURCE_DIR}/lib/core/torch_api.h <vector> <string> <memory>)
endif()

function(mshape_use_pch target)
  if(MSHAPE_USE_PCH)
    target_precompile_headers(${target} REUSE_FROM mshape_pch)
  endif()
endfunction()

# mshape_library(<module> SOURCES ... DEPS ... [TORCH])
# Declares target mshape_<module> from lib/<module>; include root is lib/ so
# headers are included as "module/header.h".
function(mshape_library name)
  cmake_parse_arguments(ARG "TORCH" "" "SOURCES;DEPS" ${ARGN})
  add_library(mshape_${name} ${ARG_SOURCES})
  add_library(mshape::${name} ALIAS mshape_${name})
  target_include_directories(mshape_${name} PUBLIC ${PROJECT_SOURCE_DIR}/lib)
  target_link_libraries(mshape_${name} PUBLIC ${ARG_DEPS})
  target_compile_options(mshape_${name} PRIVATE ${MSHAPE_WARNINGS})
  if(ARG_TORCH)
    target_link_libraries(mshape_${name} PUBLIC torch)
    mshape_use_pch(mshape_${name})
  endif()
endfunction()

# mshape_app(<name> SOURCES ... DEPS ...): an executable in apps/.
function(mshape_app name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS})
  target_compile_options(${name} PRIVATE ${MSHAPE_WARNINGS})
  mshape_use_pch(${name})
endfunction()
