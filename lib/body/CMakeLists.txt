mshape_library(body TORCH
  SOURCES
    model_data.cpp
    lbs.cpp
    blend_gemm.cpp
    skin_kernel.cpp
    skin_grad.cpp
    body_model.cpp
    measure.cpp
  DEPS mshape::core mshape::io mshape::geometry spdlog::spdlog Eigen3::Eigen)
