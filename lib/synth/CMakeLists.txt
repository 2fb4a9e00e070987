mshape_library(synth TORCH
  SOURCES pose.cpp augment.cpp framing.cpp generator.cpp preview.cpp
  DEPS mshape::body mshape::render mshape::io mshape::core spdlog::spdlog)
