#include "demo/inputs.h"

#include <algorithm>
#include <filesystem>

#include "core/error.h"
#include "core/fs.h"
#include "io/image.h"

namespace mshape::demo {

namespace fs = std::filesystem;

void ImageInputOptions::check() const {
  MSHAPE_CHECK(min_side >= 1, "min_side must be >= 1, got ", min_side);
  MSHAPE_CHECK(max_pixels >= 1, "max_pixels must be >= 1, got ", max_pixels);
}

std::vector<std::string> list_inputs(const std::vector<std::string>& args,
                                     std::vector<std::string>* problems) {
  std::vector<std::string> out;
  for (const auto& a : args) {
    std::error_code ec;
    if (fs::is_directory(a, ec)) {
      std::vector<std::string> files;
      for (const auto& e : fs::directory_iterator(a, ec)) {
        const auto name = e.path().filename().string();
        if (name.empty() || name[0] == '.') continue;
        std::error_code ec2;
        if (e.is_regular_file(ec2)) files.push_back(e.path().string());
      }
      if (ec) problems->push_back(str_cat(a, ": cannot list folder: ", ec.message()));
      std::sort(files.begin(), files.end());
      if (files.empty() && !ec) problems->push_back(str_cat(a, ": folder has no files"));
      out.insert(out.end(), files.begin(), files.end());
    } else if (fs::exists(a, ec)) {
      out.push_back(a);
    } else {
      problems->push_back(str_cat(a, ": no such file or folder"));
    }
  }
  return out;
}

bool load_input_image(const std::string& path, const ImageInputOptions& opt, InputImage* out,
                      std::string* why) {
  try {
    std::error_code ec;
    if (!fs::is_regular_file(path, ec)) {
      *why = str_cat(path, ": not a regular file");
      return false;
    }
    const auto bytes = read_file(path);
    // Header-only size check before decoding would need per-format parsing;
    // OpenCV's own limit (CV_IO_MAX_IMAGE_PIXELS) guards the decoder, and the
    // decoded size is checked here.
    cv::Mat rgb = io::decode_image_rgb(bytes.data(), bytes.size(), path);
    if (std::min(rgb.cols, rgb.rows) < opt.min_side) {
      *why = str_cat(path, ": image too small (", rgb.cols, "x", rgb.rows, ", need at least ",
                     opt.min_side, " pixels a side)");
      return false;
    }
    if (int64_t(rgb.cols) * rgb.rows > opt.max_pixels) {
      *why = str_cat(path, ": image too large (", rgb.cols, "x", rgb.rows, ", limit ",
                     opt.max_pixels, " pixels)");
      return false;
    }
    out->path = path;
    out->rgb = std::move(rgb);
    out->exif = io::read_exif_camera(bytes.data(), bytes.size());
    return true;
  } catch (const std::exception& e) {
    // io's messages already start with the file name.
    *why = e.what();
    return false;
  }
}

}  // namespace mshape::demo
