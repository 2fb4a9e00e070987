#pragma once
// A random SMPL-format model for benchmarks and tests that must not depend on
// licensed files: the arrays have SMPL's shapes and magnitudes but no
// anatomy (the same recipe as shared/peers/peer_smplx_bench.py):
// v_template ~ N(0,1)·0.3, shapedirs ~ N(0,1)·0.01, posedirs ~ N(0,1)·0.001,
// weights and J_regressor rows |N(0,1)| normalised to sum 1, SMPL parents,
// faces random vertex triples.

#include <cstdint>

#include "body/model_data.h"

namespace mshape::body {

struct RandomBodyModelOptions {
  int64_t num_vertices = kSmplNumVertices;  // 6890
  int64_t num_faces = 13776;
  int64_t num_betas = 10;
  bool pose_blendshapes = true;  // false: posedirs all zero
  uint64_t seed = 0;
};

BodyModelData random_body_model(const RandomBodyModelOptions& options = {});

}  // namespace mshape::body
