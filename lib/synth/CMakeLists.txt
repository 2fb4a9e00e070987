mshape_library(synth TORCH
  SOURCES pose.cpp augment.cpp generator.cpp preview.cpp
  DEPS mshape::encoding mshape::body mshape::render mshape::io mshape::core spdlog::spdlog)
