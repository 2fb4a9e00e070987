mshape_library(body TORCH
  SOURCES
    model_data.cpp
    lbs.cpp
    blend_gemm.cpp
    skin_kernel.cpp
    skin_grad.cpp
    body_model.cpp
    random_model.cpp
    benchmark.cpp
    mesh_ops.cpp
    open_model.cpp
    open_model_shape.cpp
    measure.cpp
  DEPS mshape::core mshape::io mshape::geometry spdlog::spdlog Eigen3::Eigen)
