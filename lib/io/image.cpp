// Image loading and PNG writing through OpenCV imgcodecs.

#include "io/image.h"

#include "core/torch_api.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/fs.h"

namespace mshape::io {

cv::Mat decode_image_rgb(const uint8_t* data, size_t size, const std::string& name) {
  MSHAPE_CHECK(size > 0, name, ": empty file, not an image");
  MSHAPE_CHECK(size <= size_t(std::numeric_limits<int>::max()), name, ": ", size,
               " bytes is too large for an image file");
  // IMREAD_COLOR | IMREAD_ANYDEPTH: three channels, alpha dropped, grayscale
  // replicated, EXIF orientation applied (IMREAD_UNCHANGED would skip the
  // rotation), and the bit depth kept so 16-bit can be scaled properly rather
  // than truncated by OpenCV's >> 8.
  check_image_integrity(data, size, name);
  const cv::Mat buf(1, int(size), CV_8UC1, const_cast<uint8_t*>(data));
  cv::Mat img;
  try {
    img = cv::imdecode(buf, cv::IMREAD_COLOR | cv::IMREAD_ANYDEPTH);
  } catch (const cv::Exception& e) {
    fail(name, ": cannot decode image (", e.err, ")");
  }
  MSHAPE_CHECK(!img.empty(), name, ": not a readable image (unknown format, or corrupt/truncated)");
  MSHAPE_CHECK(img.channels() == 3, name, ": decoded to ", img.channels(), " channels, expected 3");
  cv::Mat img8;
  switch (img.depth()) {
    case CV_8U:
      img8 = img;
      break;
    case CV_16U:
      img.convertTo(img8, CV_8U, 255.0 / 65535.0);
      break;
    case CV_32F:
    case CV_64F:
      img.convertTo(img8, CV_8U, 255.0);
      break;  // saturate_cast clamps
    default:
      fail(name, ": unsupported image bit depth (OpenCV depth ", img.depth(), ")");
  }
  cv::Mat rgb;
  cv::cvtColor(img8, rgb, cv::COLOR_BGR2RGB);
  return rgb;
}

cv::Mat load_image_rgb(const std::string& path) {
  std::vector<unsigned char> bytes = read_file(path);
  return decode_image_rgb(bytes.data(), bytes.size(), path);
}

void save_png(const std::string& path, const cv::Mat& image) {
  MSHAPE_CHECK(!image.empty(), path, ": cannot save an empty image");
  const int depth = image.depth(), ch = image.channels();
  MSHAPE_CHECK((depth == CV_8U || depth == CV_16U) && (ch == 1 || ch == 3 || ch == 4), path,
               ": save_png needs 8- or 16-bit gray/RGB/RGBA, got ", ch, " channels of depth ",
               depth);
  // A fresh destination: cvtColor into a header sharing `image`'s buffer would
  // swap the caller's pixels in place.
  cv::Mat bgr;
  if (ch == 3)
    cv::cvtColor(image, bgr, cv::COLOR_RGB2BGR);
  else if (ch == 4)
    cv::cvtColor(image, bgr, cv::COLOR_RGBA2BGRA);
  else
    bgr = image;
  std::vector<uchar> png;
  bool ok = false;
  try {
    ok = cv::imencode(".png", bgr, png);
  } catch (const cv::Exception& e) {
    fail(path, ": PNG encoding failed (", e.err, ")");
  }
  MSHAPE_CHECK(ok, path, ": PNG encoding failed");
  write_file_atomic(path, png.data(), png.size());
}

void save_png(const std::string& path, const uint8_t* pixels, int width, int height, int channels) {
  MSHAPE_CHECK(width > 0 && height > 0, path, ": cannot save an empty image (", width, "x", height,
               ")");
  MSHAPE_CHECK(channels == 1 || channels == 3 || channels == 4, path,
               ": save_png needs 1, 3 or 4 channels, got ", channels);
  // save_png converts into a fresh Mat: the caller's pixels are only read.
  save_png(path, cv::Mat(height, width, CV_8UC(channels), const_cast<uint8_t*>(pixels)));
}

at::Tensor image_to_tensor(const cv::Mat& rgb) {
  MSHAPE_CHECK(rgb.type() == CV_8UC3, "image_to_tensor: expected CV_8UC3 RGB, got type ",
               rgb.type());
  cv::Mat c = rgb.isContinuous() ? rgb : rgb.clone();
  return torch::from_blob(c.data, {c.rows, c.cols, 3}, torch::kUInt8).clone();
}

cv::Mat tensor_to_image(const at::Tensor& t_in) {
  MSHAPE_CHECK(t_in.defined(), "tensor_to_image: undefined tensor");
  MSHAPE_CHECK((t_in.dim() == 3 && t_in.size(2) == 3) || t_in.dim() == 2,
               "tensor_to_image: expected [H,W,3] or [H,W], got ", t_in.sizes());
  at::Tensor t = t_in.detach().to(torch::kCPU);
  if (t.scalar_type() == torch::kFloat32 || t.scalar_type() == torch::kFloat64) {
    t = (t * 255.0).round().clamp(0, 255).to(torch::kUInt8);
  }
  MSHAPE_CHECK(t.scalar_type() == torch::kUInt8, "tensor_to_image: expected uint8 or float, got ",
               t.scalar_type());
  t = t.contiguous();
  const int rows = int(t.size(0)), cols = int(t.size(1));
  cv::Mat m(rows, cols, t.dim() == 3 ? CV_8UC3 : CV_8UC1);
  std::memcpy(m.data, t.data_ptr(), size_t(t.numel()));
  return m;
}

}  // namespace mshape::io
