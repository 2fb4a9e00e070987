# demo: the `demo` job on groups of photos — inputs, pictures, outputs and the
# embedded sample group; the front end and the predictor are injected as
# functions, so this builds and tests without the detector and training stacks.
mshape_library(demo TORCH
  SOURCES inputs.cpp figures.cpp samples.cpp demo.cpp
  DEPS mshape::core mshape::io mshape::body mshape::render mshape::data mshape::model
       spdlog::spdlog Eigen3::Eigen ${OpenCV_LIBS})
