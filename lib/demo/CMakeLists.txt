# demo: the `demo` job on groups of photos — inputs, pictures, outputs and the
# embedded sample group (mshape::demo, with the front end and the predictor
# injected as functions) — and the session that loads the model file, the
# body model and the detector front end for the apps (mshape::demo_session).
# Two targets so the pictures and outputs build and test without the
# detector and training stacks.
mshape_library(demo TORCH
  SOURCES inputs.cpp figures.cpp samples.cpp fit.cpp viewer.cpp demo.cpp
  DEPS mshape::core mshape::io mshape::body mshape::render mshape::encoding mshape::model mshape::refine
       mshape::geometry spdlog::spdlog Eigen3::Eigen ${OpenCV_LIBS})
mshape_library(demo_session TORCH
  SOURCES session.cpp
  DEPS mshape::demo mshape::pipeline mshape::proxy spdlog::spdlog)
