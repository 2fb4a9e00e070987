#pragma once
// Helpers shared by the test executables (torch-free): a temporary folder,
// the message of an expected error, and a minimal EXIF segment.

#include <stdlib.h>

#include <cstdint>
#include <exception>
#include <filesystem>
#include <functional>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

namespace mshape::test {

// A fresh folder under the system's temporary directory (unique: mkdtemp),
// removed with its contents when the object goes.
struct TempDir {
  std::filesystem::path path;
  explicit TempDir(const std::string& prefix = "mshape_test") {
    std::string tmpl = (std::filesystem::temp_directory_path() / (prefix + "_XXXXXX")).string();
    const char* p = ::mkdtemp(tmpl.data());
    if (!p) throw std::runtime_error("cannot create a temporary folder from " + tmpl);
    path = p;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  // Path of `name` inside the folder (not created).
  std::string sub(const std::string& name) const { return (path / name).string(); }
};

// The what() of the E that fn throws, or "" when it throws nothing. An
// exception of another type escapes, so the test fails on it.
template <typename E = std::exception>
std::string error_of(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const E& e) {
    return e.what();
  }
  return "";
}

// A JPEG APP1 segment holding only an EXIF orientation tag (little-endian TIFF).
inline std::vector<unsigned char> exif_orientation_segment(uint16_t orientation) {
  using u8 = unsigned char;
  // clang-format off
  std::vector<u8> seg = {
      0xFF, 0xE1, 0, 0, 'E', 'x', 'i', 'f', 0, 0,          // APP1 marker, length (below), "Exif\0\0"
      'I', 'I', 42, 0, 8, 0, 0, 0,                         // TIFF header, first IFD at offset 8
      1, 0,                                                // one entry
      0x12, 0x01, 3, 0, 1, 0, 0, 0,                        // tag 0x0112 (orientation), SHORT x1
      u8(orientation & 0xFF), u8(orientation >> 8), 0, 0,  // value
      0, 0, 0, 0};                                         // no next IFD
  // clang-format on
  const size_t len = seg.size() - 2;  // the length field counts itself, not the marker
  seg[2] = u8(len >> 8);
  seg[3] = u8(len & 0xFF);
  return seg;
}

}  // namespace mshape::test
