// Conversions between NpyArray and at::Tensor, and the file-level entry
// points (load/save). Kept apart from npy_format.cpp so the parser builds
// without libtorch (for the fuzzer).

#include "core/torch_api.h"

#include <cstring>

#include "core/error.h"
#include "core/fs.h"
#include "io/npy.h"

namespace mshape::io {

at::Tensor NpyArray::tensor() const {
  MSHAPE_CHECK(!is_string(), "NpyArray::tensor: ", dtype_name(dtype),
               " string array has no tensor form; use strings()");
  const int64_t n = numel();
  MSHAPE_CHECK(uint64_t(n) * uint64_t(itemsize) == data.size(), "NpyArray::tensor: data has ",
               data.size(), " bytes, shape ", shape_str(shape), " ", dtype_name(dtype), " needs ",
               n * itemsize);
  if (dtype == DType::kUInt32) {
    // torch has no uint32: widen to int64 so values >= 2^31 stay exact.
    MSHAPE_CHECK(itemsize == 4, "NpyArray::tensor: uint32 itemsize ", itemsize);
    at::Tensor t = torch::empty(shape, torch::kInt64);
    int64_t* dst = t.data_ptr<int64_t>();
    for (int64_t i = 0; i < n; ++i) {
      uint32_t v;
      std::memcpy(&v, data.data() + 4 * i, 4);
      dst[i] = v;
    }
    return t;
  }
  torch::ScalarType st = torch::kFloat32;
  int64_t expect = 4;
  switch (dtype) {
    case DType::kFloat32:
      st = torch::kFloat32, expect = 4;
      break;
    case DType::kFloat64:
      st = torch::kFloat64, expect = 8;
      break;
    case DType::kInt32:
      st = torch::kInt32, expect = 4;
      break;
    case DType::kInt64:
      st = torch::kInt64, expect = 8;
      break;
    case DType::kUInt8:
      st = torch::kUInt8, expect = 1;
      break;
    case DType::kBool:
      st = torch::kBool, expect = 1;
      break;
    default:
      fail("NpyArray::tensor: unexpected dtype");
  }
  MSHAPE_CHECK(itemsize == expect, "NpyArray::tensor: itemsize ", itemsize, " for ",
               dtype_name(dtype));
  at::Tensor t = torch::empty(shape, st);
  if (!data.empty()) std::memcpy(t.data_ptr(), data.data(), data.size());
  if (dtype == DType::kBool) t = t.ne(0);  // hand-built arrays may hold bytes other than 0/1
  return t;
}

NpyArray NpyArray::from_tensor(const at::Tensor& t_in) {
  MSHAPE_CHECK(t_in.defined(), "NpyArray::from_tensor: undefined tensor");
  at::Tensor t = t_in.detach().to(torch::kCPU).contiguous();
  NpyArray a;
  switch (t.scalar_type()) {
    case torch::kFloat32:
      a.dtype = DType::kFloat32;
      break;
    case torch::kFloat64:
      a.dtype = DType::kFloat64;
      break;
    case torch::kInt32:
      a.dtype = DType::kInt32;
      break;
    case torch::kInt64:
      a.dtype = DType::kInt64;
      break;
    case torch::kUInt8:
      a.dtype = DType::kUInt8;
      break;
    case torch::kBool:
      a.dtype = DType::kBool;
      break;
    default:
      fail("NpyArray::from_tensor: unsupported tensor dtype ", t.scalar_type(),
           " (float32, float64, int32, int64, uint8, bool)");
  }
  a.itemsize = int64_t(t.element_size());
  a.shape.assign(t.sizes().begin(), t.sizes().end());
  a.data.resize(size_t(t.numel()) * size_t(a.itemsize));
  if (!a.data.empty()) std::memcpy(a.data.data(), t.data_ptr(), a.data.size());
  return a;
}

at::Tensor npz_tensor(const Npz& npz, const std::string& key, const std::string& file) {
  const NpyArray& a = npz_get(npz, key, file);
  MSHAPE_CHECK(!a.is_string(), file, ": key '", key, "': expected a numeric array, got ",
               dtype_name(a.dtype), " strings");
  return a.tensor();
}

NpyArray load_npy(const std::string& path) {
  std::vector<unsigned char> bytes = read_file(path);
  return parse_npy(bytes.data(), bytes.size(), path);
}

void save_npy(const std::string& path, const NpyArray& a) {
  std::vector<uint8_t> bytes;
  try {
    bytes = serialize_npy(a);
  } catch (const Error& e) {
    fail(path, ": ", e.what());
  }
  write_file_atomic(path, bytes.data(), bytes.size());
}

Npz load_npz(const std::string& path) {
  std::vector<unsigned char> bytes = read_file(path);
  return parse_npz(bytes.data(), bytes.size(), path);
}

void save_npz(const std::string& path, const Npz& arrays, bool compress) {
  std::vector<uint8_t> bytes;
  try {
    bytes = serialize_npz(arrays, compress);
  } catch (const Error& e) {
    fail(path, ": ", e.what());
  }
  write_file_atomic(path, bytes.data(), bytes.size());
}

}  // namespace mshape::io
