mshape_library(model TORCH
  SOURCES encoder.cpp head.cpp losses.cpp combine.cpp
  DEPS mshape::core mshape::geometry)
