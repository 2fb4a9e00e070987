#pragma once
// A procedural SMPL-format humanoid ("capsule figure") for tests and
// benchmarks that need a body-shaped mesh without any model file: 21 tapered
// elliptical capsules along an SMPL-like T-pose skeleton (y up, facing +z,
// left at +x, pelvis near the origin, ~1.7 m tall), with SMPL's joint order
// and parents, rigid skinning blended near the joints, part labels = the
// skinning joint, COCO face keypoints on the head, J_regressor rows averaging
// one ring of vertices around each joint, and smooth shape directions
// (size, girth, regional girths). Exactly `num_vertices` vertices (6890 by
// default, like SMPL; any value >= 1100 works; leftover vertices are unused
// by faces) and about 2 V faces (13,7xx for 6890). Not anatomy: the point is
// a realistic rasterisation and LBS workload and plausible silhouettes.

#include <cstdint>

#include <string>

#include "body/body_model.h"
#include "body/model_data.h"

namespace mshape::synth {

struct FigureModelOptions {
  int64_t num_vertices = 6890;
  int64_t num_betas = 10;
  bool pose_blendshapes = true;  // small deterministic posedirs (SMPL-size GEMM); else zeros
  uint64_t seed = 0;             // posedirs and regional shape-direction signs
};

body::BodyModelData make_figure_model(const FigureModelOptions& options = {});

// Body model for the generator, float32 on the CPU, from a spec: "figure"
// (the capsule figure, 6890 vertices), "figure:N" (N vertices) or the path of
// an SMPL-format npz (e.g. data/body_models/open_body_neutral.npz).
body::BodyModel load_generator_body_model(const std::string& spec, int num_betas = 10);

}  // namespace mshape::synth
