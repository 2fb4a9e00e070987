#pragma once
// The capsule figure (testing/figure_model.h) as a float32 CPU BodyModel with
// V vertices: the small body most synth tests run on.

#include "core/torch_api.h"

#include <cstdint>

#include "body/body_model.h"
#include "testing/figure_model.h"

namespace mshape::synth::test {

inline body::BodyModel figure_model(int64_t num_vertices = 2000) {
  FigureModelOptions fo;
  fo.num_vertices = num_vertices;
  body::BodyModel m(make_figure_model(fo), body::BodyModelOptions());
  m->to(torch::kFloat);
  return m;
}

}  // namespace mshape::synth::test
