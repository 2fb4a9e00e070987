#pragma once
// Helpers shared by the test executables (torch-free): a temporary folder,
// the message of an expected error, and a minimal EXIF segment.

#include <algorithm>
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

// A JPEG APP1 segment with an EXIF sub-IFD holding the camera's focal
// lengths: FocalLength (0x920A, RATIONAL focal_num/focal_den; omitted when
// focal_den is 0) and FocalLengthIn35mmFilm (0xA405, SHORT; omitted when 0),
// in either TIFF byte order. Written by hand, not by libexif, so that the
// reader (io/exif.h) is checked against the format, not against itself.
inline std::vector<unsigned char> exif_focal_segment(uint16_t focal_35mm, uint32_t focal_num,
                                                     uint32_t focal_den, bool big_endian) {
  using u8 = unsigned char;
  std::vector<u8> t;  // the TIFF block
  auto put16 = [&](uint32_t v) {
    if (big_endian) t.insert(t.end(), {u8(v >> 8), u8(v)});
    else t.insert(t.end(), {u8(v), u8(v >> 8)});
  };
  auto put32 = [&](uint32_t v) {
    if (big_endian) t.insert(t.end(), {u8(v >> 24), u8(v >> 16), u8(v >> 8), u8(v)});
    else t.insert(t.end(), {u8(v), u8(v >> 8), u8(v >> 16), u8(v >> 24)});
  };
  const uint32_t n = (focal_den != 0) + (focal_35mm != 0);
  if (big_endian) t.insert(t.end(), {'M', 'M', 0, 42});
  else t.insert(t.end(), {'I', 'I', 42, 0});
  put32(8);                                            // IFD0 at 8
  put16(1);                                            // IFD0: one entry,
  put16(0x8769); put16(4); put32(1); put32(26);        // the EXIF sub-IFD pointer (LONG) -> 26
  put32(0);                                            // no next IFD
  const uint32_t data_at = 26 + 2 + 12 * n + 4;        // after the sub-IFD
  put16(n);                                            // sub-IFD at 26, tags ascending
  if (focal_den != 0) { put16(0x920A); put16(5); put32(1); put32(data_at); }
  if (focal_35mm != 0) { put16(0xA405); put16(3); put32(1); put16(focal_35mm); put16(0); }
  put32(0);
  if (focal_den != 0) { put32(focal_num); put32(focal_den); }
  // APP1 marker, length (below), "Exif\0\0", then the TIFF block.
  std::vector<u8> seg(10 + t.size(), 0);
  const u8 head[10] = {0xFF, 0xE1, 0, 0, 'E', 'x', 'i', 'f', 0, 0};
  std::copy(head, head + 10, seg.begin());
  std::copy(t.begin(), t.end(), seg.begin() + 10);
  const size_t len = seg.size() - 2;  // the length field counts itself, not the marker
  seg[2] = u8(len >> 8);
  seg[3] = u8(len & 0xFF);
  return seg;
}

}  // namespace mshape::test
