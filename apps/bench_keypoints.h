#pragma once
#include <string>
#include <vector>

// `bench keypoints`: how the embedded front end's keypoint scores relate to
// the true visibility of each joint, on photo-like renders whose truth is
// known (apps/bench_keypoints.cpp).
int bench_keypoints_main(const std::vector<std::string>& args);
