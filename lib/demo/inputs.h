#pragma once
// The demo's input images: folders and files from the command line, decoded
// robustly. Every problem with one image is a one-line reason naming it; the
// caller logs it, skips the image and goes on (torch-free).

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "core/options.h"
#include "io/exif.h"

namespace mshape::demo {

struct ImageInputOptions {
  int min_side = 32;               // pixels; smaller images are skipped as "too small"
  int64_t max_pixels = 100000000;  // larger ones are skipped (decoder memory)
  void visit(OptionsVisitor& v) {
    v.field("min_side", min_side);
    v.field("max_pixels", max_pixels);
  }
  void check() const;
};

// One entry per candidate image, in order: a folder contributes its regular,
// non-hidden files (not recursive), sorted by name; a file is taken as given.
// A missing path or a folder with no files becomes a problem line
// ("<path>: no such file or folder", "<dir>: folder has no files") instead.
std::vector<std::string> list_inputs(const std::vector<std::string>& args,
                                     std::vector<std::string>* problems);

struct InputImage {
  std::string path;
  cv::Mat rgb;  // CV_8UC3 RGB, EXIF orientation applied (io::load_image_rgb)
  io::ExifCamera exif;  // the file's EXIF focal lengths (io/exif.h; zero: absent)
};

// Decodes `path` (io::load_image_rgb: grayscale, alpha, 16-bit, EXIF rotation
// handled) and checks its size, and reads its EXIF focal lengths (a damaged
// EXIF block is only absent: io/exif.h). Returns false with a one-line `why` naming
// the file: unreadable, empty, not an image, corrupt, too small, too large.
bool load_input_image(const std::string& path, const ImageInputOptions& options, InputImage* out,
                      std::string* why);

}  // namespace mshape::demo
