mshape_library(pipeline TORCH
  SOURCES objective.cpp trainer.cpp
  DEPS mshape::core mshape::io mshape::geometry mshape::body mshape::synth mshape::model mshape::eval)
