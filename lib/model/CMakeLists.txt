mshape_library(model TORCH
  SOURCES encoder.cpp head.cpp losses.cpp combine.cpp autocast.cpp
  DEPS mshape::core mshape::geometry)
