#include "demo/figures.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>

#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "render/camera.h"
#include "render/image_io.h"
#include "render/rasterizer.h"

namespace mshape::demo {

OrthoView weak_perspective_view(const float cam[3], const encoding::CropTransform& crop,
                                double photo_scale, int width, int height) {
  MSHAPE_CHECK(crop.scale > 0 && crop.resolution > 0, "weak_perspective_view: invalid crop");
  const double R = crop.resolution, s = cam[0];
  // crop pixel u' = (s·(x + tx) + 1)·R/2; photo u = (u' − offset_x)/scale.
  OrthoView v;
  v.k = photo_scale * s * R / (2 * crop.scale);
  v.u0 = photo_scale * ((s * cam[1] + 1) * R / 2 - crop.offset_x) / crop.scale;
  v.v0 = photo_scale * ((s * cam[2] + 1) * R / 2 - crop.offset_y) / crop.scale;
  v.width = width;
  v.height = height;
  return v;
}

OrthoView fit_view(const float* p, int64_t n, int width, int height, double margin) {
  MSHAPE_CHECK(n > 0 && width > 0 && height > 0, "fit_view: empty mesh or picture");
  float x0 = p[0], x1 = p[0], y0 = p[1], y1 = p[1];
  for (int64_t i = 0; i < n; ++i) {
    x0 = std::min(x0, p[3 * i]);
    x1 = std::max(x1, p[3 * i]);
    y0 = std::min(y0, p[3 * i + 1]);
    y1 = std::max(y1, p[3 * i + 1]);
  }
  const double w = std::max(1e-6, double(x1 - x0)), h = std::max(1e-6, double(y1 - y0));
  OrthoView v;
  v.k = std::min(width * (1 - 2 * margin) / w, height * (1 - 2 * margin) / h);
  v.u0 = 0.5 * width - v.k * 0.5 * (x0 + x1);
  v.v0 = 0.5 * height - v.k * 0.5 * (y0 + y1);
  v.width = width;
  v.height = height;
  return v;
}

std::vector<float> camera_from_body(const float* vb, int64_t n) {
  std::vector<float> out(3 * n);
  for (int64_t i = 0; i < n; ++i) {
    out[3 * i] = vb[3 * i];
    out[3 * i + 1] = -vb[3 * i + 1];
    out[3 * i + 2] = -vb[3 * i + 2];
  }
  return out;
}

std::vector<float> body_to_camera(const float* vb, int64_t n, double yaw_deg) {
  float lo[3] = {vb[0], vb[1], vb[2]}, hi[3] = {vb[0], vb[1], vb[2]};
  for (int64_t i = 0; i < n; ++i)
    for (int c = 0; c < 3; ++c) {
      lo[c] = std::min(lo[c], vb[3 * i + c]);
      hi[c] = std::max(hi[c], vb[3 * i + c]);
    }
  const double cx = 0.5 * (lo[0] + hi[0]), cz = 0.5 * (lo[2] + hi[2]);
  // Rotation about +y by -yaw: yaw 90 brings the body's left (+x) towards the
  // camera (+z in the body frame faces the camera).
  const double a = -yaw_deg * M_PI / 180, ca = std::cos(a), sa = std::sin(a);
  std::vector<float> out(3 * n);
  for (int64_t i = 0; i < n; ++i) {
    const double x = vb[3 * i] - cx, y = vb[3 * i + 1], z = vb[3 * i + 2] - cz;
    const double xr = ca * x + sa * z, zr = -sa * x + ca * z;
    out[3 * i] = float(xr);
    out[3 * i + 1] = float(-y);
    out[3 * i + 2] = float(-zr);
  }
  return out;
}

namespace {

// Orthographic through the pinhole rasteriser: at depth Z = D + z a point
// pre-scaled by Z / D projects to exactly k·x + u0. D is large against the
// body's depth so the (ignored) change of normals is < 1 %. Fills the
// pre-scaled points `p` (for shading) and the fragments.
void rasterize_ortho(const OrthoView& view, const float* vc, int64_t nv, const int32_t* faces,
                     int64_t nf, bool barycentrics, std::vector<float>& p,
                     render::Fragments& frags) {
  MSHAPE_CHECK(view.width > 0 && view.height > 0 && view.k > 0, "render_mesh: invalid view (size ",
               view.width, "x", view.height, ", scale ", view.k, ")");
  const double D = 100.0;
  p.resize(3 * nv);
  for (int64_t i = 0; i < nv; ++i) {
    const double Z = D + vc[3 * i + 2], f = Z / D;
    p[3 * i] = float(vc[3 * i] * f);
    p[3 * i + 1] = float(vc[3 * i + 1] * f);
    p[3 * i + 2] = float(Z);
  }
  render::Camera cam;
  cam.fx = cam.fy = view.k * D;
  cam.cx = view.u0;
  cam.cy = view.v0;
  cam.width = view.width;
  cam.height = view.height;
  render::RasterOptions ro;
  ro.store_barycentrics = barycentrics;
  render::rasterize(cam, p.data(), nv, faces, nf, ro, frags);
}

}  // namespace

cv::Mat render_coverage(const OrthoView& view, const float* vc, int64_t nv, const int32_t* faces,
                        int64_t nf) {
  std::vector<float> p;
  render::Fragments frags;
  rasterize_ortho(view, vc, nv, faces, nf, false, p, frags);
  cv::Mat out(view.height, view.width, CV_8UC1);
  uint8_t* o = out.ptr<uint8_t>();
  for (int64_t i = 0; i < frags.num_pixels(); ++i) o[i] = frags.face_id[i] >= 0 ? 255 : 0;
  return out;
}

cv::Mat render_mesh(const OrthoView& view, const float* vc, int64_t nv, const int32_t* faces,
                    int64_t nf, const MeshStyle& style, const cv::Mat& background) {
  MSHAPE_CHECK(
      background.empty() || (background.type() == CV_8UC3 && background.cols == view.width &&
                             background.rows == view.height),
      "render_mesh: background must be CV_8UC3 of the view's size");
  std::vector<float> p;
  render::Fragments frags;
  rasterize_ortho(view, vc, nv, faces, nf, true, p, frags);
  const uint8_t* bg = background.empty() ? nullptr : background.ptr<uint8_t>();
  cv::Mat bgc;
  if (bg && !background.isContinuous()) {
    bgc = background.clone();
    bg = bgc.ptr<uint8_t>();
  }
  auto rgb =
      render::shade_lambert(frags, p.data(), nv, faces, nf, style.shade, bg, style.vertex_rgb);
  cv::Mat out(view.height, view.width, CV_8UC3);
  std::copy(rgb.begin(), rgb.end(), out.ptr<uint8_t>());
  if (bg && style.opacity < 1.f) {
    const float a = std::clamp(style.opacity, 0.f, 1.f);
    uint8_t* o = out.ptr<uint8_t>();
    for (int64_t i = 0; i < frags.num_pixels(); ++i) {
      if (frags.face_id[i] < 0) continue;
      for (int c = 0; c < 3; ++c)
        o[3 * i + c] = uint8_t(std::lround(a * o[3 * i + c] + (1 - a) * bg[3 * i + c]));
    }
  }
  return out;
}

std::vector<float> colour_map(const std::vector<float>& values, double vmax) {
  std::vector<float> rgb(3 * values.size());
  for (size_t i = 0; i < values.size(); ++i) {
    const auto c = render::colormap(vmax > 0 ? float(values[i] / vmax) : 0.f);
    std::copy(c.begin(), c.end(), rgb.begin() + 3 * i);
  }
  return rgb;
}

double nice_ceiling(double x) {
  x = std::max(x, 1e-6);
  const double e = std::pow(10.0, std::floor(std::log10(x)));
  for (double m : {1.0, 2.0, 2.5, 5.0, 10.0})
    if (m * e >= x * (1 - 1e-12)) return m * e;
  return 10 * e;
}

cv::Mat with_colour_bar(const cv::Mat& image, double vmax, const std::string& units) {
  MSHAPE_CHECK(image.type() == CV_8UC3, "with_colour_bar: expected an RGB image");
  const int bar_w = 18, pad = 12, label_w = 62;
  const int top = std::max(12, image.rows / 12), bottom = std::max(30, image.rows / 8);
  cv::Mat out(image.rows, image.cols + pad + bar_w + label_w, CV_8UC3, cv::Scalar(255, 255, 255));
  image.copyTo(out(cv::Rect(0, 0, image.cols, image.rows)));
  const int x0 = image.cols + pad, h = std::max(2, image.rows - top - bottom);
  for (int r = 0; r < h; ++r) {
    const auto c = render::colormap(1.f - float(r) / float(h - 1));
    cv::line(out, {x0, top + r}, {x0 + bar_w - 1, top + r},
             cv::Scalar(255 * c[0], 255 * c[1], 255 * c[2]));
  }
  cv::rectangle(out, {x0, top}, {x0 + bar_w - 1, top + h - 1}, cv::Scalar(60, 60, 60));
  const double fs = 0.42;
  for (int t = 0; t <= 4; ++t) {
    const double val = vmax * t / 4;
    const int y = top + h - 1 - int(std::lround((h - 1) * t / 4.0));
    cv::line(out, {x0 + bar_w, y}, {x0 + bar_w + 4, y}, cv::Scalar(60, 60, 60));
    char buf[32];
    std::snprintf(buf, sizeof buf, vmax >= 10 ? "%.0f" : (vmax >= 1 ? "%.1f" : "%.2f"), val);
    cv::putText(out, buf, {x0 + bar_w + 7, y + 5}, cv::FONT_HERSHEY_SIMPLEX, fs,
                cv::Scalar(30, 30, 30), 1, cv::LINE_AA);
  }
  cv::putText(out, units, {x0 - 2, top + h + 20}, cv::FONT_HERSHEY_SIMPLEX, fs + 0.05,
              cv::Scalar(30, 30, 30), 1, cv::LINE_AA);
  return out;
}

cv::Mat proxy_picture(const encoding::Proxy& proxy, int min_size) {
  const int R = proxy.resolution;
  MSHAPE_CHECK(R > 0 && proxy.data.size() == size_t(18) * R * R,
               "proxy_picture: proxy data must be [18,R,R]");
  // COCO-17: 0 nose; odd ids are the person's left, even (> 0) the right.
  auto colour = [](int j) -> std::array<float, 3> {
    if (j == 0) return {0.2f, 0.9f, 0.2f};
    const float t = float((j - 1) / 2) / 7.f;  // 0 (eyes) .. 1 (ankles)
    if (j % 2 == 1) return {0.f, 1.f - 0.6f * t, 1.f};
    return {1.f, 0.65f - 0.5f * t, 0.f};
  };
  cv::Mat img(R, R, CV_8UC3);
  const float* d = proxy.data.data();
  for (int i = 0; i < R * R; ++i) {
    std::array<float, 3> px;
    px.fill(d[i] > 0.5f ? 0.55f : 0.08f);
    for (int j = 0; j < 17; ++j) {
      const float h = d[size_t(1 + j) * R * R + i];
      if (h <= 0.02f) continue;
      const auto c = colour(j);
      for (int ch = 0; ch < 3; ch++) px[ch] = std::max(px[ch], (1 - h) * px[ch] + h * c[ch]);
    }
    for (int ch = 0; ch < 3; ++ch)
      img.ptr<uint8_t>()[3 * i + ch] = uint8_t(std::lround(255 * std::clamp(px[ch], 0.f, 1.f)));
  }
  const int f = std::max(1, (min_size + R - 1) / R);
  cv::Mat big;
  cv::resize(img, big, cv::Size(R * f, R * f), 0, 0, cv::INTER_NEAREST);
  for (int j = 0; j < 17; ++j) {
    if (!proxy.visible[j]) continue;
    const auto c = colour(j);
    const cv::Point p(int(proxy.joints[2 * j] * f), int(proxy.joints[2 * j + 1] * f));
    cv::circle(big, p, std::max(2, f), cv::Scalar(255 * c[0], 255 * c[1], 255 * c[2]), -1,
               cv::LINE_AA);
    cv::circle(big, p, std::max(2, f), cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
  return big;
}

cv::Mat with_caption(const cv::Mat& image, const std::string& text) {
  cv::Mat out = image.clone();
  int base = 0;
  const double fs = std::clamp(image.cols / 700.0, 0.4, 0.8);
  const auto sz = cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, fs, 1, &base);
  cv::rectangle(out, {0, 0}, {sz.width + 10, sz.height + base + 8}, cv::Scalar(30, 30, 30), -1);
  cv::putText(out, text, {5, sz.height + 4}, cv::FONT_HERSHEY_SIMPLEX, fs,
              cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  return out;
}

cv::Mat hconcat(const std::vector<cv::Mat>& images, int gap, cv::Scalar pad) {
  MSHAPE_CHECK(!images.empty(), "hconcat: no images");
  int h = 0, w = 0;
  for (const auto& m : images) {
    MSHAPE_CHECK(m.type() == CV_8UC3, "hconcat: expected RGB images");
    h = std::max(h, m.rows);
    w += m.cols;
  }
  w += gap * int(images.size() - 1);
  cv::Mat out(h, w, CV_8UC3, pad);
  int x = 0;
  for (const auto& m : images) {
    m.copyTo(out(cv::Rect(x, (h - m.rows) / 2, m.cols, m.rows)));
    x += m.cols + gap;
  }
  return out;
}

}  // namespace mshape::demo
