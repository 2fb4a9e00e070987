#pragma once
#include <string>
#include <vector>

// `bench masks`: how the embedded front end's person masks differ from exact
// silhouettes on photo-like renders, and the same statistics for the training's
// segmentation-error augmentation (apps/bench_masks.cpp).
int bench_masks_main(const std::vector<std::string>& args);
