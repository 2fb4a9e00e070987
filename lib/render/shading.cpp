#include "render/shading.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace mshape::render {

namespace {

void check_bary(const Fragments& frags, const char* fn) {
  MSHAPE_CHECK(int64_t(frags.bary.size()) == frags.num_pixels() * 3, "render::", fn,
               ": needs barycentrics (RasterOptions::store_barycentrics = true)");
}

void check_face(int32_t f, int64_t num_faces, const char* fn) {
  MSHAPE_CHECK(f < num_faces, "render::", fn, ": fragment face id ", f, " >= num_faces ",
               num_faces);
}

}  // namespace

std::vector<uint8_t> silhouette(const Fragments& frags) {
  std::vector<uint8_t> s(frags.face_id.size());
  for (size_t i = 0; i < s.size(); ++i) s[i] = frags.face_id[i] >= 0 ? 1 : 0;
  return s;
}

std::vector<int32_t> face_labels_from_vertex_labels(const int32_t* vertex_labels,
                                                    int64_t num_vertices, const int32_t* faces,
                                                    int64_t num_faces) {
  std::vector<int32_t> out(num_faces);
  for (int64_t f = 0; f < num_faces; ++f) {
    int32_t l[3];
    for (int k = 0; k < 3; ++k) {
      const int32_t v = faces[3 * f + k];
      MSHAPE_CHECK(v >= 0 && v < num_vertices, "render::face_labels_from_vertex_labels: face ", f,
                   " vertex ", v, " out of range");
      l[k] = vertex_labels[v];
    }
    out[f] = (l[1] == l[2]) ? l[1] : l[0];  // majority if any, else first vertex
  }
  return out;
}

std::vector<int32_t> label_image(const Fragments& frags, const int32_t* face_labels,
                                 int64_t num_faces) {
  std::vector<int32_t> out(frags.face_id.size(), -1);
  for (size_t i = 0; i < out.size(); ++i) {
    const int32_t f = frags.face_id[i];
    if (f < 0) continue;
    check_face(f, num_faces, "label_image");
    out[i] = face_labels[f];
  }
  return out;
}

std::vector<int32_t> label_image_from_vertices(const Fragments& frags, const int32_t* faces,
                                               int64_t num_faces, const int32_t* vertex_labels,
                                               int64_t num_vertices) {
  check_bary(frags, "label_image_from_vertices");
  std::vector<int32_t> out(frags.face_id.size(), -1);
  for (size_t i = 0; i < out.size(); ++i) {
    const int32_t f = frags.face_id[i];
    if (f < 0) continue;
    check_face(f, num_faces, "label_image_from_vertices");
    const float* b = &frags.bary[3 * i];
    const int k = (b[0] >= b[1] && b[0] >= b[2]) ? 0 : (b[1] >= b[2] ? 1 : 2);
    const int32_t v = faces[3 * f + k];
    MSHAPE_CHECK(v >= 0 && v < num_vertices, "render::label_image_from_vertices: vertex ", v,
                 " out of range");
    out[i] = vertex_labels[v];
  }
  return out;
}

std::vector<float> interpolate_vertex_attributes(const Fragments& frags, const int32_t* faces,
                                                 int64_t num_faces, const float* attrs,
                                                 int64_t num_vertices, int channels,
                                                 const float* background) {
  check_bary(frags, "interpolate_vertex_attributes");
  MSHAPE_CHECK(channels > 0, "render::interpolate_vertex_attributes: channels must be > 0");
  const int64_t n = frags.num_pixels();
  std::vector<float> out(n * channels, 0.f);
  for (int64_t i = 0; i < n; ++i) {
    float* o = &out[i * channels];
    const int32_t f = frags.face_id[i];
    if (f < 0) {
      if (background) std::copy(background, background + channels, o);
      continue;
    }
    check_face(f, num_faces, "interpolate_vertex_attributes");
    const float* b = &frags.bary[3 * i];
    for (int k = 0; k < 3; ++k) {
      const int32_t v = faces[3 * f + k];
      MSHAPE_CHECK(v >= 0 && v < num_vertices, "render::interpolate_vertex_attributes: vertex ", v,
                   " out of range");
      const float* a = attrs + int64_t(v) * channels;
      for (int c = 0; c < channels; ++c) o[c] += b[k] * a[c];
    }
  }
  return out;
}

std::vector<float> vertex_normals(const float* vertices, int64_t num_vertices, const int32_t* faces,
                                  int64_t num_faces) {
  std::vector<double> acc(num_vertices * 3, 0.0);
  for (int64_t f = 0; f < num_faces; ++f) {
    const int32_t ia = faces[3 * f], ib = faces[3 * f + 1], ic = faces[3 * f + 2];
    MSHAPE_CHECK(ia >= 0 && ia < num_vertices && ib >= 0 && ib < num_vertices && ic >= 0 &&
                     ic < num_vertices,
                 "render::vertex_normals: face ", f, " has a vertex index out of range");
    const float *a = vertices + 3 * ia, *b = vertices + 3 * ib, *c = vertices + 3 * ic;
    const double e1[3] = {double(b[0]) - a[0], double(b[1]) - a[1], double(b[2]) - a[2]};
    const double e2[3] = {double(c[0]) - a[0], double(c[1]) - a[1], double(c[2]) - a[2]};
    // Cross product length = twice the area: area weighting comes for free.
    const double n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                         e1[0] * e2[1] - e1[1] * e2[0]};
    for (int32_t v : {ia, ib, ic})
      for (int k = 0; k < 3; ++k) acc[3 * v + k] += n[k];
  }
  std::vector<float> out(num_vertices * 3, 0.f);
  for (int64_t v = 0; v < num_vertices; ++v) {
    const double* n = &acc[3 * v];
    const double len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    if (len > 0)
      for (int k = 0; k < 3; ++k) out[3 * v + k] = float(n[k] / len);
  }
  return out;
}

std::vector<uint8_t> shade_lambert(const Fragments& frags, const float* vertices_cam,
                                   int64_t num_vertices, const int32_t* faces, int64_t num_faces,
                                   const ShadeOptions& options, const uint8_t* background_rgb,
                                   const float* vertex_rgb) {
  const bool need_bary = options.smooth || vertex_rgb != nullptr;
  if (need_bary) check_bary(frags, "shade_lambert");
  const int64_t n = frags.num_pixels();
  std::vector<uint8_t> out(n * 3);

  double l[3] = {options.light_dir[0], options.light_dir[1], options.light_dir[2]};
  const double ll = std::sqrt(l[0] * l[0] + l[1] * l[1] + l[2] * l[2]);
  MSHAPE_CHECK(ll > 0, "render::shade_lambert: light_dir must be non-zero");
  for (double& x : l) x /= ll;

  std::vector<float> vn;
  if (options.smooth) vn = vertex_normals(vertices_cam, num_vertices, faces, num_faces);

  auto to8 = [](double x) { return uint8_t(std::lround(std::clamp(x, 0.0, 1.0) * 255.0)); };
  for (int64_t i = 0; i < n; ++i) {
    uint8_t* o = &out[3 * i];
    const int32_t f = frags.face_id[i];
    if (f < 0) {
      if (background_rgb) {
        std::copy(background_rgb + 3 * i, background_rgb + 3 * i + 3, o);
      } else {
        for (int k = 0; k < 3; ++k) o[k] = to8(options.background[k]);
      }
      continue;
    }
    check_face(f, num_faces, "shade_lambert");
    const int32_t idx[3] = {faces[3 * f], faces[3 * f + 1], faces[3 * f + 2]};
    double nrm[3] = {0, 0, 0};
    if (options.smooth) {
      const float* b = &frags.bary[3 * i];
      for (int k = 0; k < 3; ++k)
        for (int c = 0; c < 3; ++c) nrm[c] += double(b[k]) * vn[3 * idx[k] + c];
    } else {
      const float *a = vertices_cam + 3 * idx[0], *bb = vertices_cam + 3 * idx[1],
                  *c = vertices_cam + 3 * idx[2];
      const double e1[3] = {double(bb[0]) - a[0], double(bb[1]) - a[1], double(bb[2]) - a[2]};
      const double e2[3] = {double(c[0]) - a[0], double(c[1]) - a[1], double(c[2]) - a[2]};
      nrm[0] = e1[1] * e2[2] - e1[2] * e2[1];
      nrm[1] = e1[2] * e2[0] - e1[0] * e2[2];
      nrm[2] = e1[0] * e2[1] - e1[1] * e2[0];
    }
    const double len = std::sqrt(nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]);
    const double cosang =
        len > 0 ? std::fabs(nrm[0] * l[0] + nrm[1] * l[1] + nrm[2] * l[2]) / len : 0.0;
    const double shade = options.ambient + options.diffuse * cosang;
    double albedo[3] = {options.colour[0], options.colour[1], options.colour[2]};
    if (vertex_rgb) {
      const float* b = &frags.bary[3 * i];
      for (int c = 0; c < 3; ++c) {
        albedo[c] = 0;
        for (int k = 0; k < 3; ++k) albedo[c] += double(b[k]) * vertex_rgb[3 * idx[k] + c];
      }
    }
    for (int c = 0; c < 3; ++c) o[c] = to8(albedo[c] * shade);
  }
  return out;
}

std::vector<uint8_t> to_rgb8(const std::vector<float>& rgb) {
  std::vector<uint8_t> out(rgb.size());
  for (size_t i = 0; i < rgb.size(); ++i)
    out[i] = uint8_t(std::lround(std::clamp(double(rgb[i]), 0.0, 1.0) * 255.0));
  return out;
}

}  // namespace mshape::render
