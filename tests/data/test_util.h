#pragma once
// Shared helpers of the data tests: a temporary folder and a small body model.

#include <filesystem>
#include <string>

#include "body/body_model.h"
#include "common/test_support.h"
#include "testing/figure_model.h"

// Beside TempDir & co. of common/test_support.h, in the same namespace.
namespace mshape::test {

// 2000-vertex capsule figure (no model file needed), float32 CPU.
inline body::BodyModel& test_model() {
  static body::BodyModel model = [] {
    synth::FigureModelOptions fo;
    fo.num_vertices = 2000;
    fo.pose_blendshapes = false;
    return body::BodyModel(synth::make_figure_model(fo), body::BodyModelOptions{});
  }();
  return model;
}

inline void copy_tree(const std::string& from, const std::string& to) {
  std::filesystem::copy(from, to, std::filesystem::copy_options::recursive);
}

}  // namespace mshape::test
