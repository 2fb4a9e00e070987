#pragma once
// Small image helpers for visualisation: a colour map and a tile grid
// (torch-free; OpenCV is used in the .cpp only). Pictures are written by
// io::save_png (io/image.h), the project's one PNG writer: render itself
// writes no files.

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace mshape::render {

// Maps t in [0,1] (clamped) to an RGB colour of a perceptually ordered map
// (viridis-like: dark blue → green → yellow), components in [0,1].
std::array<float, 3> colormap(float t);

// Places `tiles` (each [h,w,3] uint8, all the same size) into a grid with
// `cols` columns and `gap` pixels of `gap_rgb` between them; returns the grid
// [H,W,3] and its size.
std::vector<uint8_t> tile_grid(const std::vector<std::vector<uint8_t>>& tiles, int w, int h,
                               int cols, int gap, std::array<uint8_t, 3> gap_rgb, int* out_w,
                               int* out_h);

}  // namespace mshape::render
