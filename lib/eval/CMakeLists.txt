mshape_library(eval TORCH
  SOURCES metrics.cpp
  DEPS mshape::core)
