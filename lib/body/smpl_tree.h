#pragma once
// SMPL's kinematic tree (torch- and Eigen-free): 24 joints in SMPL order
// (pelvis, L hip, R hip, spine1, L knee, R knee, spine2, L ankle, R ankle,
// spine3, L foot, R foot, neck, L collar, R collar, head, L shoulder,
// R shoulder, L elbow, R elbow, L wrist, R wrist, L hand, R hand), each with
// its parent; the root's parent is -1. The one copy of this table for the
// open body model, the random and figure test models and the builders.

#include <array>
#include <cstdint>

namespace mshape::body {

constexpr int64_t kNumJoints = 24;  // SMPL kinematic chain
inline constexpr std::array<int, kNumJoints> kSmplParents = {
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21};

}  // namespace mshape::body
