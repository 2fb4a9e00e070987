mshape_library(eval TORCH
  SOURCES metrics.cpp calibration.cpp
  DEPS mshape::core)
