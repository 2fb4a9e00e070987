mshape_library(geometry TORCH
  SOURCES rotation.cpp projection.cpp fit_translation.cpp
  DEPS mshape::core)
