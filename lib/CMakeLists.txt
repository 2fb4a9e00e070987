# Bottom to top; each module is one library target with declared dependencies.
foreach(module core io geometry body render synth model data refine eval proxy pipeline demo)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
