#pragma once
// Image files: load as 8-bit RGB, save PNG atomically.
//
// Torch-free header (at::Tensor is forward declared). Pixels are cv::Mat in
// RGB channel order (not OpenCV's BGR) everywhere in this project.

#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace at {
class Tensor;
}  // namespace at

namespace mshape::io {

// Loads any format OpenCV decodes (JPEG, PNG, BMP, TIFF, WebP, ...) as
// CV_8UC3 RGB, [H,W]:
//  - EXIF orientation is applied (as cv::IMREAD_COLOR does), so a portrait
//    phone photo comes back upright;
//  - grayscale is replicated to three channels;
//  - an alpha channel is dropped (colour channels kept as stored);
//  - 16-bit data is scaled to 8 bits by 255/65535 (rounded), float data
//    in [0,1] by 255 (clamped).
// Throws mshape::Error naming the file if it is missing, empty, not an image or
// corrupt; JPEG and PNG data must also pass check_image_integrity (a
// truncated file is an error, not a partly grey picture).
cv::Mat load_image_rgb(const std::string& path);
// The same from encoded bytes in memory; `name` is used in error messages.
cv::Mat decode_image_rgb(const uint8_t* data, size_t size, const std::string& name);

// Rejects damaged JPEG and PNG data (other formats pass unchecked): throws
// mshape::Error "<name>: corrupt or truncated JPEG (libjpeg: <its message>)"
// when libjpeg warns while decoding (premature end of file, corrupt entropy
// data, ...), or "<name>: corrupt or truncated PNG (<what>)" when a chunk is
// cut short, fails its CRC, or IEND is missing. Torch-free; no allocation
// beyond one decoded row (JPEG is decoded at 1/8 scale).
void check_image_integrity(const uint8_t* data, size_t size, const std::string& name);

// Writes a PNG atomically (temporary file + rename; parent folders created).
// `image`: CV_8UC1 (gray), CV_8UC3 (RGB) or CV_8UC4 (RGBA), or the 16-bit
// variants CV_16UC1/3/4. Throws mshape::Error naming the file otherwise.
void save_png(const std::string& path, const cv::Mat& image);
// The same for raw 8-bit pixels, row-major [H,W,C], C = 1 (gray), 3 (RGB) or
// 4 (RGBA): what render's tile_grid and rasteriser produce.
void save_png(const std::string& path, const uint8_t* pixels, int width, int height, int channels);

// CV_8UC3 RGB [H,W] <-> [H,W,3] uint8 tensor (copies; the tensor is contiguous).
at::Tensor image_to_tensor(const cv::Mat& rgb);
// Accepts [H,W,3] or [H,W] (gray), uint8, or float32/float64 in [0,1]
// (clamped, rounded); returns CV_8UC3 RGB or CV_8UC1.
cv::Mat tensor_to_image(const at::Tensor& t);

}  // namespace mshape::io
