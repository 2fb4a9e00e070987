#pragma once
// NumPy .npy / .npz reading and writing, to and from at::Tensor.
//
// Torch-free header (at::Tensor is forward declared; include torch where you
// call tensor()).
//
// Supported dtypes: float32 (<f4), float64 (<f8), int32 (<i4), int64 (<i8),
// uint8 (|u1), uint32 (<u4), bool (|b1), fixed-width unicode (<U{n}) and
// fixed-width byte strings (|S{n}); C and Fortran order (Fortran arrays are
// returned in C order); npz members stored or deflated. Big-endian data is
// byte-swapped. Every malformed or truncated input throws mshape::Error naming
// the file and, inside an npz, the key.

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace at {
class Tensor;
}  // namespace at

namespace mshape::io {

enum class DType { kFloat32, kFloat64, kInt32, kInt64, kUInt8, kUInt32, kBool, kUnicode, kBytes };

// One array as stored: dtype, shape, and the element bytes in C order,
// little-endian. For kUnicode each element is `itemsize` bytes of UTF-32
// (itemsize = 4 * n); for kBytes `itemsize` raw bytes, NUL padded.
struct NpyArray {
  DType dtype = DType::kFloat32;
  std::vector<int64_t> shape;
  int64_t itemsize = 4;
  std::vector<uint8_t> data;

  int64_t numel() const;
  bool is_string() const { return dtype == DType::kUnicode || dtype == DType::kBytes; }

  // Numeric arrays as a contiguous CPU tensor of the matching dtype
  // (uint32 widens to int64, since torch has no uint32). Throws for strings.
  at::Tensor tensor() const;
  // String arrays, flattened in C order, trailing NULs stripped, UTF-8.
  std::vector<std::string> strings() const;

  static NpyArray from_tensor(const at::Tensor& t);
  // unicode=true gives <U{maxlen} (input must be valid UTF-8), else |S{maxlen}
  // (raw bytes); maxlen >= 1. An empty `shape` means 1-D [s.size()]; otherwise
  // its product must equal s.size().
  static NpyArray from_strings(const std::vector<std::string>& s, std::vector<int64_t> shape = {},
                               bool unicode = true);
};

using Npz = std::map<std::string, NpyArray>;

// Parse .npy bytes (format versions 1.0, 2.0, 3.0); `name` prefixes error
// messages ("file.npz: key 'x': ..."). Trailing bytes after the data are an error.
NpyArray parse_npy(const uint8_t* data, size_t size, const std::string& name);
// Format 1.0 (2.0 when the header exceeds 65535 bytes), C order, little-endian.
// Throws if `a` is inconsistent (data size != numel * itemsize, bad itemsize).
std::vector<uint8_t> serialize_npy(const NpyArray& a);

NpyArray load_npy(const std::string& path);
void save_npy(const std::string& path, const NpyArray& a);

// Keys are member names without the ".npy" suffix. The zip layer is libzip's
// (zip64, data descriptors, stored or deflated members, CRC-32 verified);
// a corrupt or truncated archive, a duplicate key or a bad member is one
// mshape::Error naming `name` (and the key).
Npz load_npz(const std::string& path);
Npz parse_npz(const uint8_t* data, size_t size, const std::string& name);
// Zip archive of "<key>.npy" members (libzip; zip64 when sizes need it);
// compress=true deflates them. Same arrays, same bytes (fixed time stamps).
std::vector<uint8_t> serialize_npz(const Npz& arrays, bool compress = false);
// Written atomically (temporary file + rename). compress=true deflates members.
void save_npz(const std::string& path, const Npz& arrays, bool compress = false);

// Convenience: required key lookups with a clear error naming file and key.
const NpyArray& npz_get(const Npz& npz, const std::string& key, const std::string& file);
at::Tensor npz_tensor(const Npz& npz, const std::string& key, const std::string& file);

std::string dtype_name(DType d);  // "float32", ..., "unicode", "bytes"
// "[6890,3,10]"
std::string shape_str(const std::vector<int64_t>& shape);

}  // namespace mshape::io
