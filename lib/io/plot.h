#pragma once
// Minimal line plots written as PNG (OpenCV drawing): loss curves during
// training, sorted per-sample error curves and reliability diagrams in eval.

#include <string>
#include <vector>

namespace mshape::io {

struct PlotSeries {
  std::string label;
  std::vector<double> x, y;  // equal length; non-finite points are skipped
};

struct PlotOptions {
  std::string title;
  std::string x_label, y_label;
  int width = 800, height = 500;
  bool log_y = false;  // log10 axis (non-positive values skipped)
};

// Draws every series with axes, ticks and a legend; writes the PNG atomically.
// Throws mshape::Error naming `path` if it cannot be written.
void save_line_plot(const std::string& path, const std::vector<PlotSeries>& series,
                    const PlotOptions& options = {});

}  // namespace mshape::io
