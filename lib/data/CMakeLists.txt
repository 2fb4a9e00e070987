mshape_library(data TORCH
  SOURCES npz_check.cpp ssp3d.cpp pw3d.cpp proxy.cpp
  DEPS mshape::core mshape::io mshape::body mshape::geometry mshape::render mshape::synth
       spdlog::spdlog ${OpenCV_LIBS})
