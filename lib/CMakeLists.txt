# Bottom to top; each module is one library target with declared dependencies.
# bodybuild (the open-model builder) and testing (fixtures, figure body) are
# tooling: linked by tools, benchmarks and tests, never by the runtime apps.
foreach(module core io geometry body bodybuild render encoding synth model data refine eval proxy pipeline demo testing)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
