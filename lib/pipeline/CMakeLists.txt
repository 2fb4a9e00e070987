mshape_library(pipeline TORCH
  SOURCES distributed.cpp objective.cpp trainer.cpp
          model_file.cpp predictor.cpp synthetic_set.cpp evaluate.cpp
  DEPS mshape::core mshape::io mshape::geometry mshape::body mshape::synth mshape::model mshape::eval
       mshape::data mshape::render)
