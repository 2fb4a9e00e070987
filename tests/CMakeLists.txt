# One test executable per module (tests/<module>/*.cpp), all sharing one
# Catch2 main; ctest runs each TEST_CASE as its own test.
find_package(Catch2 REQUIRED)
include(Catch)

add_library(mshape_test_main OBJECT main.cpp)
target_link_libraries(mshape_test_main PUBLIC Catch2::Catch2)

# mshape_test(<module> DEPS ...): builds tests_<module> from tests/<module>/*.cpp.
function(mshape_test module)
  cmake_parse_arguments(ARG "TORCH" "" "DEPS" ${ARGN})
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/*.cpp)
  if(NOT srcs)
    return()
  endif()
  add_executable(tests_${module} ${srcs} $<TARGET_OBJECTS:mshape_test_main>)
  target_link_libraries(tests_${module} PRIVATE Catch2::Catch2 ${ARG_DEPS})
  target_include_directories(tests_${module} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})  # common/
  target_compile_options(tests_${module} PRIVATE ${MSHAPE_WARNINGS})
  target_compile_definitions(tests_${module} PRIVATE
    MSHAPE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  if(ARG_TORCH)
    mshape_use_pch(tests_${module})
  endif()
  catch_discover_tests(tests_${module} WORKING_DIRECTORY ${PROJECT_BINARY_DIR}
    PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=1")
endfunction()

# Bottom to top, as in lib/. Tests may link the tooling targets: mshape::testing
# (fixtures, figure body, random model) and mshape::bodybuild (the open model).
mshape_test(core DEPS mshape::core)
mshape_test(io TORCH DEPS mshape::io)
mshape_test(geometry TORCH DEPS mshape::geometry)
mshape_test(body TORCH DEPS mshape::body mshape::bodybuild mshape::testing)
mshape_test(bodybuild TORCH DEPS mshape::bodybuild)
mshape_test(render TORCH DEPS mshape::render)
mshape_test(encoding TORCH DEPS mshape::encoding)
mshape_test(synth TORCH DEPS mshape::synth mshape::testing)
mshape_test(model TORCH DEPS mshape::model)
mshape_test(data TORCH DEPS mshape::data mshape::testing)
mshape_test(eval TORCH DEPS mshape::eval mshape::geometry)
mshape_test(proxy TORCH DEPS mshape::proxy mshape::testing)
mshape_test(pipeline TORCH DEPS mshape::pipeline mshape::synth mshape::bodybuild mshape::testing)
if(TARGET tests_pipeline)
  # The multi-process and kill tests run the real train app.
  target_compile_definitions(tests_pipeline PRIVATE MSHAPE_TRAIN_BIN="$<TARGET_FILE:train>")
  add_dependencies(tests_pipeline train)
endif()
mshape_test(refine TORCH DEPS mshape::refine mshape::demo mshape::bodybuild)
mshape_test(demo TORCH DEPS mshape::demo mshape::bodybuild)
mshape_test(demo_session TORCH DEPS mshape::demo_session mshape::bodybuild)

# The evaluation tests also run the real binaries.
if(TARGET tests_pipeline AND TARGET eval AND TARGET export_model)
  target_compile_definitions(tests_pipeline PRIVATE MSHAPE_EVAL_BIN="$<TARGET_FILE:eval>"
                                                    MSHAPE_EXPORT_MODEL_BIN="$<TARGET_FILE:export_model>")
  add_dependencies(tests_pipeline eval export_model)
endif()
