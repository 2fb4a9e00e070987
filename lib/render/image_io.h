#pragma once
// Writing pictures (PNG) and small image helpers for visualisation
// (torch-free; OpenCV is used in the .cpp only).

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace mshape::render {

// Writes an 8-bit image, row-major [H,W,C] with C = 1 (grey), 3 (RGB) or
// 4 (RGBA), as PNG, atomically; creates missing folders. Throws mshape::Error
// naming the path on failure.
void write_png(const std::string& path, const uint8_t* pixels, int width, int height, int channels);

// Reads an image file as [H,W,3] RGB uint8; throws mshape::Error naming the path.
std::vector<uint8_t> read_rgb(const std::string& path, int* width, int* height);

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
