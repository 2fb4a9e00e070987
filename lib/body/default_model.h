#pragma once
// The body model every app uses unless the config's `body_model` key names
// another SMPL-format npz: the open body model, built by `build_body_model`
// (lib/bodybuild) during setup and loaded like any SMPL file (body/model_data.h).

namespace mshape::body {

// Relative to the repository root (apps resolve it).
constexpr const char* kDefaultBodyModelPath = "data/body_models/open_body_neutral.npz";

}  // namespace mshape::body
