#include "io/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <opencv2/imgproc.hpp>

#include "io/image.h"

namespace mshape::io {

namespace {
const cv::Scalar kColours[] = {{31, 119, 180},  {255, 127, 14}, {44, 160, 44},   {214, 39, 40},
                               {148, 103, 189}, {140, 86, 75},  {227, 119, 194}, {127, 127, 127}};

std::string tick_text(double v) {
  char buf[32];
  const double a = std::fabs(v);
  if (a != 0 && (a < 1e-2 || a >= 1e7)) {
    std::snprintf(buf, sizeof buf, "%.1e", v);
  } else if (a >= 1e3) {
    // Whole numbers (training steps): "17000", not %.3g's "1.7e+04".
    std::snprintf(buf, sizeof buf, "%.0f", v);
  } else {
    std::snprintf(buf, sizeof buf, "%.3g", v);
  }
  return buf;
}
}  // namespace

void save_line_plot(const std::string& path, const std::vector<PlotSeries>& series,
                    const PlotOptions& o) {
  // Images in this project are RGB (io/image.h), so colours are given as RGB.
  cv::Mat img(o.height, o.width, CV_8UC3, cv::Scalar(255, 255, 255));
  const int left = 80, right = 20, top = o.title.empty() ? 20 : 40, bottom = 50;
  const int pw = o.width - left - right, ph = o.height - top - bottom;
  auto ty = [&](double y) { return o.log_y ? std::log10(y) : y; };
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
  for (const auto& s : series) {
    for (size_t i = 0; i < std::min(s.x.size(), s.y.size()); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i]) || (o.log_y && s.y[i] <= 0)) continue;
      x0 = std::min(x0, s.x[i]);
      x1 = std::max(x1, s.x[i]);
      y0 = std::min(y0, ty(s.y[i]));
      y1 = std::max(y1, ty(s.y[i]));
    }
  }
  if (!(x0 <= x1)) x0 = 0, x1 = 1, y0 = 0, y1 = 1;  // nothing to draw: empty axes
  if (x1 - x0 < 1e-12) x1 = x0 + 1;
  if (y1 - y0 < 1e-12) y0 -= 0.5, y1 += 0.5;
  const double pad = 0.05 * (y1 - y0);
  y0 -= pad;
  y1 += pad;
  auto px = [&](double x) { return left + (x - x0) / (x1 - x0) * pw; };
  auto py = [&](double y) { return top + ph - (ty(y) - y0) / (y1 - y0) * ph; };
  const cv::Scalar black(0, 0, 0), grey(220, 220, 220);
  const auto font = cv::FONT_HERSHEY_SIMPLEX;
  for (int i = 0; i <= 5; ++i) {
    const double yv = y0 + (y1 - y0) * i / 5.0, xv = x0 + (x1 - x0) * i / 5.0;
    const int yp = int(top + ph - double(i) / 5.0 * ph), xp = int(left + double(i) / 5.0 * pw);
    cv::line(img, {left, yp}, {left + pw, yp}, grey, 1);
    cv::line(img, {xp, top}, {xp, top + ph}, grey, 1);
    cv::putText(img, tick_text(o.log_y ? std::pow(10.0, yv) : yv), {4, yp + 4}, font, 0.4, black);
    // x labels centred on their line, kept inside the image (the last one
    // sits on the right edge).
    const std::string xt = tick_text(xv);
    int baseline = 0;
    const int tw = cv::getTextSize(xt, font, 0.4, 1, &baseline).width;
    const int tx = std::clamp(xp - tw / 2, 0, o.width - tw - 2);
    cv::putText(img, xt, {tx, top + ph + 18}, font, 0.4, black);
  }
  cv::rectangle(img, {left, top}, {left + pw, top + ph}, black, 1);
  if (!o.title.empty()) cv::putText(img, o.title, {left, 25}, font, 0.6, black, 1, cv::LINE_AA);
  if (!o.x_label.empty())
    cv::putText(img, o.x_label, {left + pw / 2 - 30, o.height - 10}, font, 0.45, black);
  if (!o.y_label.empty()) cv::putText(img, o.y_label, {4, top - 6}, font, 0.45, black);
  for (size_t k = 0; k < series.size(); ++k) {
    const auto& s = series[k];
    const auto c = kColours[k % 8];
    std::vector<cv::Point> pts;
    for (size_t i = 0; i < std::min(s.x.size(), s.y.size()); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i]) || (o.log_y && s.y[i] <= 0)) continue;
      pts.emplace_back(int(std::lround(px(s.x[i]))), int(std::lround(py(s.y[i]))));
    }
    if (pts.size() >= 2) cv::polylines(img, pts, false, c, 2, cv::LINE_AA);
    if (pts.size() == 1) cv::circle(img, pts[0], 3, c, cv::FILLED);
    const int ly = top + 18 + int(k) * 18;
    cv::line(img, {left + pw - 150, ly - 4}, {left + pw - 130, ly - 4}, c, 2);
    cv::putText(img, s.label, {left + pw - 125, ly}, font, 0.45, black, 1, cv::LINE_AA);
  }
  save_png(path, img);
}

}  // namespace mshape::io
