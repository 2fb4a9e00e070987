# data: the evaluation datasets (SSP-3D, 3DPW) and their proxies (the
# encoding itself is lib/encoding). Runtime deps: core, io, encoding.
mshape_library(data TORCH
  SOURCES npz_check.cpp ssp3d.cpp pw3d.cpp proxy.cpp
  DEPS mshape::core mshape::io mshape::encoding spdlog::spdlog ${OpenCV_LIBS})
# The test-only dataset fixtures (rendered from a body model) are
# lib/testing (mshape_testing).
