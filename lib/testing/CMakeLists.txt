# testing: code for tests, benchmarks and developer tools only, never linked
# by the runtime apps (demo, eval, train, export_model): dataset fixtures in
# the real SSP-3D / 3DPW layouts (fixtures.h), the capsule figure body
# (figure_model.h) and a random SMPL-shaped model (random_model.h). The code
# keeps the namespace of the concept it stands in for (data::, synth::, body::).
mshape_library(testing TORCH
  SOURCES fixtures.cpp figure_model.cpp random_model.cpp
  DEPS mshape::core mshape::io mshape::geometry mshape::body mshape::render mshape::synth
       mshape::data spdlog::spdlog ${OpenCV_LIBS})
