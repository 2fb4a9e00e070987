# bodybuild: the open body model's builder (implicit template, marching
# tetrahedra, QEM decimation, PCA, skinning weights; docs/body_models.md),
# run by `build_body_model` at setup time. The runtime only loads its npz
# (body/default_model.h), so no runtime library links this.
mshape_library(bodybuild
  SOURCES mesh_ops.cpp open_model_shape.cpp open_model.cpp
  DEPS mshape::core mshape::io mshape::body spdlog::spdlog Eigen3::Eigen)
