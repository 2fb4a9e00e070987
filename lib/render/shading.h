#pragma once
// Images derived from Fragments (torch-free): silhouette, part labels,
// Lambertian shading and per-vertex colour interpolation.
// All images are row-major [H,W] or [H,W,C], pixel index row*W+col.

#include <array>
#include <cstdint>
#include <vector>

#include "render/camera.h"
#include "render/rasterizer.h"

namespace mshape::render {

// [H*W] uint8, 1 where a face covers the pixel centre, else 0.
std::vector<uint8_t> silhouette(const Fragments& frags);

// Per-face labels from per-vertex labels [V] (e.g. 24 body parts): the label
// held by at least two of a face's vertices, else that of its first vertex.
std::vector<int32_t> face_labels_from_vertex_labels(const int32_t* vertex_labels,
                                                    int64_t num_vertices, const int32_t* faces,
                                                    int64_t num_faces);

// [H*W] int32 per-pixel label: face_labels[face_id], -1 on background.
std::vector<int32_t> label_image(const Fragments& frags, const int32_t* face_labels,
                                 int64_t num_faces);

// [H*W] int32 per-pixel label from per-vertex labels [V]: the label of the
// face vertex with the largest barycentric weight (needs frags.bary), -1 on
// background.
std::vector<int32_t> label_image_from_vertices(const Fragments& frags, const int32_t* faces,
                                               int64_t num_faces, const int32_t* vertex_labels,
                                               int64_t num_vertices);

// [H*W*C] float32: per-vertex attributes attrs [V,C] interpolated with the
// perspective-correct barycentrics (needs frags.bary); background pixels get
// `background` [C] (zeros if null). Used for per-vertex colour renders
// (e.g. uncertainty maps) and any other smooth vertex quantity.
std::vector<float> interpolate_vertex_attributes(const Fragments& frags, const int32_t* faces,
                                                 int64_t num_faces, const float* attrs,
                                                 int64_t num_vertices, int channels,
                                                 const float* background = nullptr);

// Area-weighted vertex normals [V,3] (unit length; zero for unused vertices),
// outward for counter-clockwise faces.
std::vector<float> vertex_normals(const float* vertices, int64_t num_vertices, const int32_t* faces,
                                  int64_t num_faces);

struct ShadeOptions {
  std::array<float, 3> colour = {0.72f, 0.76f, 0.86f};  // albedo, RGB in [0,1]
  std::array<float, 3> background = {1.f, 1.f, 1.f};    // RGB in [0,1] (if no image given)
  // Direction the light travels, camera frame (default: from behind the camera,
  // slightly from above-left). Normalised internally.
  std::array<float, 3> light_dir = {0.3f, 0.4f, 1.f};
  float ambient = 0.25f;
  float diffuse = 0.75f;
  bool smooth = true;  // interpolated vertex normals (needs frags.bary), else face normals
};

// [H*W*3] uint8 RGB Lambertian render: colour * (ambient + diffuse * |n . l|)
// (two-sided, so inconsistent winding never renders black). Background pixels
// take `background_rgb` [H*W*3] uint8 if given, else options.background.
// `vertex_rgb` [V,3] in [0,1], if given, replaces options.colour per vertex.
std::vector<uint8_t> shade_lambert(const Fragments& frags, const float* vertices_cam,
                                   int64_t num_vertices, const int32_t* faces, int64_t num_faces,
                                   const ShadeOptions& options = {},
                                   const uint8_t* background_rgb = nullptr,
                                   const float* vertex_rgb = nullptr);

// Converts [H*W*3] float RGB in [0,1] to uint8 (clamped, rounded).
std::vector<uint8_t> to_rgb8(const std::vector<float>& rgb);

}  // namespace mshape::render
