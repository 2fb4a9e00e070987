mshape_library(geometry TORCH
  SOURCES rotation.cpp projection.cpp
  DEPS mshape::core)
